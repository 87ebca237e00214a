"""Reading what someone else wrote: the ground floor every other part of the core stands on.

* :mod:`~cave.files.jsonlines` -- strict JSON per line, the one reading loop of the tracking log
  and the session file;
* :mod:`~cave.files.yamlfile` -- a YAML file the user wrote (walls.yaml, study files, darkening
  tables), every failure one line naming the file;
* :mod:`~cave.files.numbers` -- numbers taken from foreign input (never raises; None when unusable);
* :mod:`~cave.files.problems` -- a bounded list of one-line problem reports with a total.

May import: :mod:`cave.errors` only (and the standard library, PyYAML).
"""
