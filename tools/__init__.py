"""tools: the ``cave`` command and the jobs above the processes.

:func:`tools.cli.main` is the ``cave`` entry point (``[project.scripts]``); it dispatches each
subcommand to the ``main(argv) -> int`` of the module that owns it, imported only when used.
Every command line is here: :mod:`tools.options` holds the option value types, and
:mod:`tools.roles` the command lines of ``cave master``, ``cave wall`` and ``cave track``, which
call ``run(args)`` of :mod:`master.main`, :mod:`wall_node.main` and :mod:`tracking.server`.

* ``cave run``: :mod:`tools.run`, with :mod:`tools.launch` (the pure launch plan) and
  :mod:`tools.supervise` (the child processes); :mod:`tools.report` and :mod:`tools.preview`
  write its stats, plots and unfolded previews.
* Desk tools: :mod:`tools.sim` (``cave sim``), :mod:`tools.render` (``cave render``),
  :mod:`tools.check` (``cave check``), :mod:`tools.figures`, :mod:`tools.pattern`,
  :mod:`tools.replay`, :mod:`tools.view`, :mod:`tools.study` with :mod:`tools.study_wand`.
* Installation: :mod:`tools.remote` (``cave launch`` over SSH), :mod:`tools.keys`,
  :mod:`tools.calibrate`, :mod:`tools.reference` (the walls.yaml reference page).
* :mod:`tools.bench` (``cave bench``) and :mod:`tools.fuzz_inputs` (hostile documents through
  every file and payload reader).

Imports (DESIGN.md §1, ``tests/unit/test_layering.py``): every part (``cave``, ``cluster``,
``tracking``, ``wall_node``, ``master``); no part imports ``tools``.
"""
