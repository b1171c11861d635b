"""The package as a user installs it: `maturin build` gives a wheel that installs into a fresh
virtual environment beside the torch wheel (its libtorch found by the rpath, relative to the
package) and runs the env there."""

import os
import pathlib
import subprocess
import sys
import sysconfig
import venv
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def site_packages(prefix):
    return pathlib.Path(sysconfig.get_path("purelib", vars={"base": str(prefix), "platbase": str(prefix)}))


@pytest.mark.skipif(sys.platform != "linux", reason="the rpath check reads an ELF file")
def test_the_wheel_installs_into_a_fresh_venv_and_runs(tmp_path):
    maturin = pathlib.Path(sys.prefix) / "bin" / "maturin"
    # The dev profile reuses `make python`'s build (a release build is a cold one); libtorch is
    # the torch wheel's, not bundled (as torch's extension packages do), so no auditwheel repair.
    build = ["build", "--quiet", "--profile", "dev", "--strip", "--auditwheel", "skip", "-o", str(tmp_path / "dist")]
    subprocess.run([str(maturin), *build],
                   cwd=ROOT / "python", check=True)
    (wheel,) = (tmp_path / "dist").glob("articulate-*.whl")
    with zipfile.ZipFile(wheel) as z:
        (so,) = [n for n in z.namelist() if n.endswith(".so")]
        z.extract(so, tmp_path / "unzipped")
    dynamic = subprocess.run(["readelf", "-d", str(tmp_path / "unzipped" / so)], capture_output=True, text=True, check=True).stdout
    runpath = next(line for line in dynamic.splitlines() if "RUNPATH" in line or "RPATH" in line)
    assert "[$ORIGIN/../torch/lib:" in runpath, f"the wheel finds libtorch beside it first: {runpath}"

    # A fresh venv with this machine's torch wheel beside the package (linked in, not 3 GB
    # downloaded again) and the other dependencies from the development venv.
    fresh = tmp_path / "fresh"
    venv.create(fresh, with_pip=True)
    dev_site, fresh_site = site_packages(sys.prefix), site_packages(fresh)
    import torch
    torch_dir = pathlib.Path(torch.__file__).parent
    (fresh_site / "torch").symlink_to(torch_dir, target_is_directory=True)
    (fresh_site / "dev-deps.pth").write_text(f"{dev_site}\n")
    python = fresh / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True)
    script = (
        "import articulate, gymnasium, numpy as np\n"
        f"assert articulate.__file__.startswith({str(fresh_site)!r}), articulate.__file__\n"
        "env = gymnasium.make('articulate/Busybox-v0', domain='door', normalize_actions=True)\n"
        "obs, info = env.reset(seed=1_000_003)\n"
        "_, reward, *_ = env.step(np.zeros(3))\n"
        "print(obs['image'].shape, reward)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "PYTHONPATH")}
    out = subprocess.run([str(python), "-c", script], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("(118, 116, 3)"), out.stdout
