"""cave/ must import and work with the hardware packages absent (moderngl, zmq, serial, glfw)."""

import subprocess
import sys
import textwrap
from pathlib import Path

from tests.timing import scaled

ROOT = Path(__file__).resolve().parents[2]


def test_core_imports_without_heavy_packages():
    code = textwrap.dedent(
        """
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in {'moderngl', 'zmq', 'serial', 'glfw', 'PIL'}:
                    raise ImportError('blocked ' + name)
        sys.meta_path.insert(0, Block())
        import pkgutil, importlib, cave
        for m in pkgutil.walk_packages(cave.__path__, 'cave.'):  # every module of every subpackage
            importlib.import_module(m.name)
        from tools.check import main
        assert main([]) == 0
        print('PURE-OK')
        """
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=scaled(60))
    assert out.returncode == 0, out.stderr
    assert "PURE-OK" in out.stdout


def test_cluster_imports_without_gl_or_serial():
    code = textwrap.dedent(
        """
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in {'moderngl', 'serial', 'glfw', 'PIL', 'master', 'wall_node', 'tracking', 'tools'}:
                    raise ImportError('blocked ' + name)
        sys.meta_path.insert(0, Block())
        import pkgutil, importlib, cluster
        for m in pkgutil.iter_modules(cluster.__path__):
            importlib.import_module('cluster.' + m.name)
        print('CLUSTER-OK')
        """
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=scaled(60))
    assert out.returncode == 0, out.stderr
    assert "CLUSTER-OK" in out.stdout
