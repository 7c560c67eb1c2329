"""sofntsm fmu build: sources inside, a binary for this platform, rebuilt only when a source changes."""

import zipfile

import pytest

from plant_fmu.build import binary_path_in_fmu, build_fmu, fmu_contents, is_up_to_date


@pytest.mark.parametrize("version", [3, 2])
def test_built_fmu_holds_sources_and_binary(tmp_path, version):
    path = build_fmu(version, tmp_path / "arm.fmu")
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
    assert binary_path_in_fmu(version) in names
    assert {"sources/core.c", "sources/two_link_arm.c", f"sources/fmi{version}Functions.c",
            "sources/variables.def", "modelDescription.xml"} <= names


def test_rebuilds_only_when_sources_change(tmp_path):
    path = build_fmu(3, tmp_path / "arm.fmu")
    built_at = path.stat().st_mtime_ns
    assert build_fmu(3, path) == path and path.stat().st_mtime_ns == built_at  # up to date: untouched

    # an FMU whose physics source differs from today's is stale
    stale = tmp_path / "stale.fmu"
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(stale, "w") as target:
        for item in source.infolist():
            content = source.read(item)
            if item.filename == "sources/two_link_arm.c":
                content += b"\n/* edited */\n"
            target.writestr(item, content)
    assert not is_up_to_date(stale, 3)
    build_fmu(3, stale)
    assert is_up_to_date(stale, 3)
    with zipfile.ZipFile(stale) as archive:
        assert archive.read("sources/two_link_arm.c") == fmu_contents(3)["sources/two_link_arm.c"]


def test_unknown_fmi_version_is_refused(tmp_path):
    with pytest.raises(ValueError, match="FMI version must be 2 or 3"):
        build_fmu(1, tmp_path / "arm.fmu")


@pytest.mark.parametrize("text", ["plain", "a < b & c > d", 'say "hi"', "it's", "both \" and '", "tab\tnew\nline\rend",
                                  "&amp; already", ""])
def test_attributes_are_quoted_as_saxutils_quotes_them(text):
    from xml.sax.saxutils import quoteattr as sax_quoteattr

    from plant_fmu.model_description import quoteattr

    assert quoteattr(text) == sax_quoteattr(text)


def test_an_fmu_with_a_file_of_the_same_size_but_other_bytes_is_stale(tmp_path):
    """The check compares sizes and CRC-32s from the archive's directory: an edit that keeps a file's
    length (a digit changed) still makes the FMU stale, and so does a missing file."""
    path = build_fmu(3, tmp_path / "arm.fmu")
    for name, change in (("sources/two_link_arm.c", lambda content: content.replace(b"0", b"1", 1)),
                         ("modelDescription.xml", lambda content: content.replace(b"9.81", b"9.82", 1)),
                         ("sources/model.h", None)):
        edited = tmp_path / f"edited-{name.replace('/', '-')}.fmu"
        with zipfile.ZipFile(path) as source, zipfile.ZipFile(edited, "w") as target:
            for item in source.infolist():
                content = source.read(item)
                if item.filename == name:
                    if change is None:
                        continue
                    content = change(content)
                    assert len(content) == item.file_size and content != source.read(item)
                target.writestr(item, content)
        assert not is_up_to_date(edited, 3), name
    assert is_up_to_date(path, 3)
