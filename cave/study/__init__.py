"""The paper's experiment (Watanabe & Makino §3.3) as data: study files, designs, results, tables.

Pure (no processes, no GL): ``tools/study.py`` (``cave study run`` / ``cave study report``) runs
the conditions on the walls and asks the questions; this package says what to run, in which
order, what an answer looks like on disk and what the paper's tables are made of. One module
per concept, their names re-exported here:

* :mod:`~cave.study.studyfile` -- the study file (YAML): objects, conditions, questions, checked
  with every problem named (:class:`StudyError`);
* :mod:`~cave.study.design` -- the order of conditions per participant (fixed, random, a
  Williams Latin square) and the configuration of each condition;
* :mod:`~cave.study.results` -- the results file: every answer fsynced, read back checked,
  what a resumed session still has to ask;
* :mod:`~cave.study.tables` -- the report: Table 2 and Table 3 layouts, correlations, a darkening
  table for ``highlight.darkening: {from_study: FILE}``;
* :mod:`~cave.study.answering` -- answers from the wand: button edges, joystick steps.
* :mod:`~cave.study.procedures` -- adaptive procedures (``procedure:``): staircases and QUEST+,
  one track per condition, their state replayed from the answers;
* :mod:`~cave.study.psychometric` -- psychometric functions, the simulated observer, the
  maximum-likelihood fit and its bootstrap interval.

May import: :mod:`cave.errors`, :mod:`cave.files`, :mod:`cave.geometry`, :mod:`cave.model` and
:mod:`cave.config`. Used only by ``tools/study.py`` and ``tools/study_wand.py``.
"""

from cave.study.design import (
    Trial,
    condition_config,
    design,
    factors_of,
    williams_rows,
)
from cave.study.results import (
    MAX_RESULT_INT,
    MAX_RESULTS_LINE,
    RESULTS_FORMAT,
    Results,
    ResultsWriter,
    head_summary,
    read_results,
    remaining,
)
from cave.study.studyfile import (
    FACTORS,
    ID_CHARS,
    KIND,
    LIKERT7,
    MAX_SCALE_POINTS,
    NO_SWITCHING_OMEGA,
    ORDERS,
    PAPER_OMEGA,
    VERSION,
    YES_NO,
    Condition,
    Question,
    Scale,
    Study,
    StudyError,
    StudyObject,
    load_study,
    parse_study,
)
from cave.study.tables import (
    Table2Row,
    Table3Row,
    answers_from_table2,
    correlations,
    darkening_points,
    format_report,
    pearson,
    table2,
    table3,
)

__all__ = [
    "Condition",
    "FACTORS",
    "ID_CHARS",
    "KIND",
    "LIKERT7",
    "MAX_RESULTS_LINE",
    "MAX_RESULT_INT",
    "MAX_SCALE_POINTS",
    "NO_SWITCHING_OMEGA",
    "ORDERS",
    "PAPER_OMEGA",
    "Question",
    "RESULTS_FORMAT",
    "Results",
    "ResultsWriter",
    "Scale",
    "Study",
    "StudyError",
    "StudyObject",
    "Table2Row",
    "Table3Row",
    "Trial",
    "VERSION",
    "YES_NO",
    "answers_from_table2",
    "condition_config",
    "correlations",
    "darkening_points",
    "design",
    "factors_of",
    "format_report",
    "head_summary",
    "load_study",
    "parse_study",
    "pearson",
    "read_results",
    "remaining",
    "table2",
    "table3",
    "williams_rows",
]
