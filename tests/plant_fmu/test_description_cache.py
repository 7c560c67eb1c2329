"""The model description of a cached FMU is parsed once per archive content and kept beside it
(plant_fmu.description_cache); a changed archive, a damaged entry or an FMU outside the cache folder
is read by FMPy as before. The instance's folder holds no sources."""

import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from plant_fmu import description_cache
from plant_fmu.description_cache import SUFFIX, cache_path, cached_model_description
from plant_fmu.plant import PlantFmu

ROOT = Path(__file__).parents[2]


@pytest.fixture
def cached_fmu(fmu3, tmp_path, monkeypatch):
    """A copy of the FMU in a cache folder of its own (SOFNTSM_CACHE_DIR), with no description kept yet."""
    monkeypatch.setenv("SOFNTSM_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "cache" / "fmu" / fmu3.name
    path.parent.mkdir(parents=True)
    shutil.copyfile(fmu3, path)
    return path


def _parses(monkeypatch) -> list[Path]:
    """FMPy's read_model_description as the cache calls it, counted."""
    calls = []
    real = description_cache.read_model_description

    def counted(path):
        calls.append(Path(path))
        return real(path)

    monkeypatch.setattr(description_cache, "read_model_description", counted)
    return calls


def test_a_cached_fmus_description_is_parsed_once_and_then_taken_from_beside_it(cached_fmu, monkeypatch):
    parses = _parses(monkeypatch)
    first = cached_model_description(cached_fmu)
    assert parses == [cached_fmu] and cache_path(cached_fmu) == cached_fmu.with_name(cached_fmu.name + SUFFIX)
    again = cached_model_description(cached_fmu)
    assert parses == [cached_fmu]  # not parsed again
    assert again.guid == first.guid and [v.name for v in again.modelVariables] == [v.name for v in first.modelVariables]


def test_an_archive_changed_since_is_parsed_anew(cached_fmu, monkeypatch):
    cached_model_description(cached_fmu)
    kept = cache_path(cached_fmu)
    key, description = pickle.loads(kept.read_bytes())
    description.guid = "not the archive's"  # what a stale entry would give
    kept.write_bytes(pickle.dumps((key, description)))
    assert cached_model_description(cached_fmu).guid == "not the archive's"  # the entry is what is used
    with zipfile.ZipFile(cached_fmu, "a") as archive:  # other bytes, same model: a rebuilt FMU
        archive.comment = b"rebuilt"
    parses = _parses(monkeypatch)
    assert cached_model_description(cached_fmu).guid != "not the archive's"
    assert parses == [cached_fmu]


@pytest.mark.parametrize("damage", [b"", b"\x80\x05not a pickle", pickle.dumps("a string")])
def test_a_damaged_entry_is_parsed_anew_and_replaced(cached_fmu, monkeypatch, damage):
    expected = cached_model_description(cached_fmu).guid
    cache_path(cached_fmu).write_bytes(damage)
    parses = _parses(monkeypatch)
    assert cached_model_description(cached_fmu).guid == expected and len(parses) == 1
    assert cached_model_description(cached_fmu).guid == expected and len(parses) == 1  # replaced


def test_an_fmu_outside_the_cache_folder_gets_nothing_written_beside_it(fmu3, tmp_path, monkeypatch):
    monkeypatch.setenv("SOFNTSM_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "elsewhere" / fmu3.name
    path.parent.mkdir()
    shutil.copyfile(fmu3, path)
    parses = _parses(monkeypatch)
    cached_model_description(path)
    cached_model_description(path)
    assert cache_path(path) is None and len(parses) == 2
    assert sorted(p.name for p in path.parent.iterdir()) == [fmu3.name]


def test_a_read_only_cache_folder_is_read_as_without_a_cache(cached_fmu, monkeypatch):
    if os.geteuid() == 0:
        monkeypatch.setattr(description_cache.tempfile, "mkstemp", _refused)
    else:
        cached_fmu.parent.chmod(0o555)
    try:
        assert cached_model_description(cached_fmu).guid
        assert not cache_path(cached_fmu).exists()
    finally:
        cached_fmu.parent.chmod(0o755)


def _refused(*args, **kwargs):
    raise PermissionError("read-only")


def test_a_plant_of_a_cached_fmu_imports_no_xml_parser_and_unpacks_no_sources(cached_fmu):
    """lxml and FMPy's schema validation are what the cache saves a command's start."""
    PlantFmu(cached_fmu).close()  # the entry is written
    code = ("import sys\nfrom pathlib import Path\nfrom plant_fmu.plant import PlantFmu\n"
            f"plant = PlantFmu({str(cached_fmu)!r})\n"
            "unpacked = sorted(p.relative_to(plant._unzipdir).parts[0] for p in Path(plant._unzipdir).rglob('*'))\n"
            "print(plant.n_joints, 'lxml' in sys.modules, sorted(set(unpacked)))\nplant.close()\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60,
                            env={**os.environ, "SOFNTSM_CACHE_DIR": str(cached_fmu.parents[1])})
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().split(maxsplit=2) == ["2", "False", "['binaries', 'modelDescription.xml']"]
