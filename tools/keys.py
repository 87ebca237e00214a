"""``cave keys DIR``: CURVE key pairs for the master and every configured wall.

Writes ``DIR/master.key`` and ``DIR/master.key_secret``, and ``DIR/walls/<wall>.key`` and
``DIR/walls/<wall>.key_secret`` for each wall of the configuration. Copy the master's secret
only to the master host and each wall's secret only to its render node; every host needs
``master.key`` (public) and the master needs all of ``walls/*.key``. Then set, in walls.yaml,
``cluster.security: {curve: true, master_key: DIR/master, wall_keys: DIR/walls}``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from cave.config import default_config_path, load_config_or_report
from tools import options


def main(argv: list[str] | None = None) -> int:
    p = options.parser("cave keys", "Generate CURVE key pairs for the cluster (secret keys mode 0600).")
    p.add_argument("dir", type=options.output_folder, help="folder to write the keys into")
    p.add_argument("--config", default=str(default_config_path()), help="walls.yaml naming the walls")
    p.add_argument("--force", action="store_true", help="overwrite existing keys")
    a = p.parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    from cluster.curve import generate

    root = Path(a.dir)
    walls = root / "walls"
    if (root / "master.key_secret").exists() and not a.force:
        print(f"error: {root / 'master.key_secret'} exists; use --force to replace the keys", file=sys.stderr)
        return 2
    if walls.exists() and not walls.is_dir():
        print(f"error: {walls} is a file; the wall keys go into a folder of that name", file=sys.stderr)
        return 2
    try:
        walls.mkdir(parents=True, exist_ok=True)
        generate(root, "master")
        generate(root, "monitor")  # cave view's: it may watch, never speak for a wall
        for wall in config.walls:
            generate(walls, wall.name)
    except OSError as exc:
        print(f"error: cannot write the keys into {root}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"wrote keys for the master, {len(config.walls)} walls and the monitor (cave view) to {root}")
    print(
        f"set in walls.yaml: cluster.security: {{curve: true, master_key: {root / 'master'}, wall_keys: {walls}}}"
    )
    return 0
