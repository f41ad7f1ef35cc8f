"""Package boundaries from DESIGN.md: the generator stays light and never pulls in torch."""

import subprocess
import sys


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print('\\n'.join(sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_hoilgen_cli_does_not_import_torch_or_the_model():
    loaded = _modules_after("import hoilgen.cli")
    assert "torch" not in loaded
    assert not any(m == "hoil_model" or m.startswith("hoil_model.") for m in loaded)


def test_cli_entry_points_report_usage_errors_in_one_line():
    for prog in ("hoilgen", "hoil"):
        proc = subprocess.run(
            [sys.executable, "-c", f"import {prog if prog == 'hoilgen' else 'hoil_model'}.cli as c; c.main(['no-such-command'])"],
            capture_output=True, text=True,
        )
        assert proc.returncode == 2
        assert proc.stderr.strip().count("\n") == 0
        assert proc.stderr.startswith(f"{prog}: error:")
