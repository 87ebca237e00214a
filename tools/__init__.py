"""tools: the ``cave`` command and the jobs above the processes (``cave run``, reports, previews,
``cave render``, ``check``, ``keys``, ``bench``). May import every part; no part imports it."""
