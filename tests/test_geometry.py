"""The specimen specs of ``geometries/`` and their loader :func:`ngvpf.geometry.geometry_spec`."""
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from ngvpf.geometry import geometries_dir, geometry_spec, membrane_mesh, spec_names
from ngvpf.params import BarGeometry, MembraneGeometry, ParameterError

SHIPPED = {"pure_shear": MembraneGeometry, "pure_shear_reduced": MembraneGeometry,
           "bar": BarGeometry, "bar_reduced": BarGeometry, "bar_homogeneous": BarGeometry}


def test_every_shipped_spec_loads_as_its_kind():
    assert set(spec_names()) == set(SHIPPED)
    for name, cls in SHIPPED.items():
        assert type(geometry_spec(name)) is cls, name


def test_the_paper_specimen_is_the_dataclass_default():
    # docs/model.md section 5: [0, 40] x [0, 100], a0 = 10.  The dataclass defaults and the
    # spec file say the same; this keeps them from drifting apart
    # (the band excepted: the file meshes it in the rectangles of the default cutting runs)
    g = geometry_spec("pure_shear")
    band = ("band_mesh", "band_h_across")
    assert {k: v for k, v in g.to_dict().items() if k not in band} == {
        k: v for k, v in MembraneGeometry().to_dict().items() if k not in band}
    assert (g.band_mesh, g.band_h, g.band_h_across) == ("structured", 0.25, 0.154)
    assert (g.half_width, g.height, g.crack_length) == (40.0, 100.0, 10.0)
    b = geometry_spec("bar")
    assert (b.length, b.weak_factor) == (40.0, 0.99)        # Fig. 5: 1 % weaker centre


def test_changes_replace_fields_and_are_validated():
    g = geometry_spec("pure_shear", band_h=0.1, band_mesh="structured")
    assert (g.band_h, g.band_mesh, g.height) == (0.1, "structured", 100.0)
    # the file's column width belongs to its band_h and band_mesh: a change of either alone
    # gives squares (band_h refines both ways; a free band has no columns), a change of the
    # diagonal keeps it
    assert g.band_h_across is None
    assert geometry_spec("pure_shear", band_mesh="free").band_h_across is None
    assert geometry_spec("pure_shear", band_diagonal="rising").band_h_across == 0.154
    assert geometry_spec("pure_shear", band_h=0.2, band_h_across=0.1).band_h_across == 0.1
    with pytest.raises(ParameterError, match=r"band_h = 0.9 is out of range.*\(0.0, 0.5\]"):
        geometry_spec("pure_shear", band_h=0.9)
    with pytest.raises(ParameterError, match=r"unknown key 'geometry.thickness'"):
        geometry_spec("bar", thickness=1.0)


def test_an_unknown_name_lists_the_specs_there():
    with pytest.raises(ParameterError, match=r"'pure_sheer'.*pure_shear_reduced"):
        geometry_spec("pure_sheer")


def test_a_spec_file_of_ones_own(tmp_path, monkeypatch):
    f = tmp_path / "wide.toml"
    f.write_text('kind = "membrane"\n[geometry]\nhalf_width = 60.0\nheight = 50.0\n')
    g = geometry_spec(f)
    # the fields the file leaves out take the dataclass defaults
    assert (g.half_width, g.height, g.band_h) == (60.0, 50.0, MembraneGeometry().band_h)
    # a directory of one's own, by name
    monkeypatch.setenv("NGVPF_GEOMETRIES", str(tmp_path))
    assert geometries_dir() == tmp_path and spec_names() == ["wide"]
    assert geometry_spec("wide") == g


@pytest.mark.parametrize("text, message", [
    ('kind = "plate"\n[geometry]\n', r"kind must be one of \['bar', 'membrane'\], got 'plate'"),
    ('[geometry]\nlength = 10.0\n', r"kind must be one of .* got None"),
    ('kind = "bar"\nlength = 10.0\n', r"unknown key\(s\) \['length'\]"),
    ('kind = "bar"\ngeometry = 3\n', r"\[geometry\] must be a table"),
    ('kind = "bar"\n[geometry]\nlength = 10.0\nh_fine = \n', r"not valid TOML"),
    ('kind = "bar"\n[geometry]\nlength = 2.0\n', r"geometry.length = 2.0 is out of range"),
])
def test_a_bad_spec_file_is_refused_with_its_path(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match=message) as e:
        geometry_spec(f)
    assert str(f) in str(e.value)
    with pytest.raises(ParameterError, match="no file"):
        geometry_spec(tmp_path / "missing.toml")


def test_the_reduced_specimen_meshes_with_its_named_boundaries(tmp_path, monkeypatch):
    monkeypatch.setenv("NGVPF_MESH_CACHE", str(tmp_path))
    g = geometry_spec("pure_shear_reduced")
    mesh = membrane_mesh(g)
    # (netgen names the internal edges between the band and the rest "default")
    assert {"clamp", "crack", "ligament", "top", "bottom"} <= set(mesh.GetBoundaries())
    xs = [v.point[0] for v in mesh.vertices]
    ys = [v.point[1] for v in mesh.vertices]
    assert (min(xs), max(xs), min(ys), max(ys)) == pytest.approx((0.0, 20.0, 0.0, 30.0))


def test_the_cutting_study_takes_its_specimen_from_a_spec(tmp_path):
    from ngvpf.studies import cutting
    assert cutting().geometry == geometry_spec("pure_shear")
    assert cutting(quick=True).geometry == geometry_spec("pure_shear_reduced")
    # the band options replace the specimen's; the others are the spec file's
    f = tmp_path / "short.toml"
    f.write_text('kind = "membrane"\n[geometry]\nheight = 60.0\nband_h = 0.177\n'
                 'band_mesh = "structured"\n')
    g = cutting(specimen=f).geometry
    assert (g.height, g.band_h, g.band_mesh) == (60.0, 0.177, "structured")
    g = cutting(specimen=f, band_h=0.125).geometry
    assert (g.height, g.band_h, g.band_mesh) == (60.0, 0.125, "structured")
    # a bar is no specimen for a cutting run
    with pytest.raises(ParameterError, match="geometry"):
        cutting(specimen="bar")


@pytest.mark.slow
def test_an_installed_wheel_holds_the_package_and_finds_its_specs(tmp_path):
    # pip install of the repository (not -e) must carry geometries/, or every named spec is
    # missing.  Built from a copy, so that the clone gets no build/ directory; ~20 s (pip
    # fetches setuptools for the isolated build).
    root = Path(__file__).resolve().parents[1]
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(root / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(root / "ngvpf", src / "ngvpf", ignore=ignore)
    shutil.copytree(root / "geometries", src / "geometries", ignore=ignore)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["wheel", "--no-deps", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, timeout=600)
    wheel, = (tmp_path / "dist").glob("ngvpf-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    # every module of the package (a new subpackage must be listed in pyproject's packages)
    modules = {p.relative_to(root).as_posix() for p in (root / "ngvpf").rglob("*.py")
               if "__pycache__" not in p.parts}
    specs = {f"ngvpf/geometries/{n}.toml" for n in SHIPPED}
    assert modules | specs <= names, sorted(modules | specs - names)

    site = tmp_path / "site"
    subprocess.run(pip + ["install", "--no-deps", "--target", str(site), str(wheel)],
                   check=True, timeout=600)
    env = {k: v for k, v in os.environ.items() if k != "NGVPF_GEOMETRIES"}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run(
        [sys.executable, "-c", "import ngvpf.geometry as g; print(g.geometries_dir()); "
         "print(' '.join(g.spec_names())); print(type(g.geometry_spec('bar')).__name__)"],
        cwd=tmp_path, env=env, check=True, capture_output=True, text=True, timeout=300)
    where, found, kind = out.stdout.split("\n")[:3]
    assert Path(where) == site / "ngvpf" / "geometries"
    assert set(found.split()) == set(SHIPPED) and kind == "BarGeometry"
