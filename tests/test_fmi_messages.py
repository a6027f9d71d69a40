"""Every refusal of pyco.fmi.FMU, word for word: what is wrong and what to do."""

from __future__ import annotations

import re
import shutil
import zipfile

import pytest

from pyco.fmi import FMU, FMUFormatError


def _rewrite(src, dst, edit_xml=None, drop=lambda name: False, edit=None):
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for item in a.infolist():
            if drop(item.filename):
                continue
            data = a.read(item.filename)
            if item.filename == "modelDescription.xml" and edit_xml:
                data = edit_xml(data.decode()).encode()
            b.writestr(item, data)
    return dst


def _refusal(path, **kw) -> str:
    with pytest.raises(FMUFormatError) as info:
        FMU(path, **kw)
    return str(info.value)


def test_missing_and_not_a_zip(tmp_path):
    assert _refusal(tmp_path / "nope.fmu") == f"{tmp_path / 'nope.fmu'}: no such file"
    bad = tmp_path / "bad.fmu"
    bad.write_text("not an FMU")
    assert _refusal(bad) == f"{bad} is not an FMU: it is not a zip archive"


def _flip_a_byte_of(src, dst, member, stored):
    """A copy of ``src`` with one byte of ``member``'s stored data flipped (CRC left as it was)."""
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for item in a.infolist():
            data = a.read(item.filename)
            if item.filename == member and stored:
                item.compress_type = zipfile.ZIP_STORED
            b.writestr(item, data)
    data = bytearray(dst.read_bytes())
    with zipfile.ZipFile(dst) as z:
        info = z.getinfo(member)
    data[info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + 5] ^= 0xFF
    dst.write_bytes(bytes(data))
    return dst


def test_a_member_failing_its_checksum(dfjm_fmu, tmp_path):
    bad = _flip_a_byte_of(dfjm_fmu, tmp_path / "crc.fmu", "sources/DFJM.mo", stored=True)
    assert _refusal(bad) == f"{bad} is corrupt: sources/DFJM.mo fails its checksum"


def test_a_deflated_member_with_corrupt_data(dfjm_fmu, tmp_path):
    bad = _flip_a_byte_of(dfjm_fmu, tmp_path / "deflated.fmu", "sources/DFJM.mo", stored=False)
    assert "is corrupt" in _refusal(bad)


def test_no_model_description(dfjm_fmu, tmp_path):
    bad = _rewrite(dfjm_fmu, tmp_path / "nomd.fmu", drop=lambda n: n == "modelDescription.xml")
    assert _refusal(bad) == f"{bad} is not an FMU: it has no modelDescription.xml"


def test_other_fmi_versions_and_kinds(dfjm_fmu, tmp_path):
    one = _rewrite(dfjm_fmu, tmp_path / "one.fmu", edit_xml=lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))
    assert _refusal(one) == (f"{one} is an FMI 1.0 FMU; pyco runs FMI 2.0 and 3.0 FMUs: "
                             "re-export the model as FMI 2.0 or 3.0")
    # a Model Exchange-only FMU is no refusal any more (issue 9): pyco integrates it itself
    me = _rewrite(dfjm_fmu, tmp_path / "me.fmu",
                  edit_xml=lambda x: re.sub(r"<CoSimulation.*?</CoSimulation>", "", x, flags=re.S))
    with FMU(me) as fmu:
        assert fmu.interface == "me"


def test_an_unreadable_model_description(dfjm_fmu, tmp_path):
    broken = _rewrite(dfjm_fmu, tmp_path / "broken.fmu", edit_xml=lambda x: x[: len(x) // 2])
    assert _refusal(broken).startswith(f"{broken}: cannot read modelDescription.xml: ")


def test_no_binary_for_this_platform(dfjm_fmu, tmp_path):
    nobin = _rewrite(dfjm_fmu, tmp_path / "nobin.fmu", drop=lambda n: n.startswith("binaries/"))
    assert _refusal(nobin) == (f"{nobin} has no binary for linux64 (it has: none), but it carries sources/: open it "
                               "with compile_sources=True (CLI: --compile) to build one")
    bare = _rewrite(dfjm_fmu, tmp_path / "bare.fmu", drop=lambda n: n.startswith(("binaries/", "sources/")))
    assert _refusal(bare) == f"{bare} has no binary for linux64 and no sources to build one (it has: none)"


def test_an_extracted_directory_opens_in_place(dfjm_fmu, tmp_path):
    folder = tmp_path / "x"
    with zipfile.ZipFile(dfjm_fmu) as z:
        z.extractall(folder)
    with FMU(folder) as fmu:
        assert fmu.unzip_dir == folder and fmu.model_identifier == "DFJM"
        assert float(fmu.default_experiment.stepSize) == 1e-3
        inst = fmu.instantiate()
        inst.setup_experiment()
        inst.enter_initialization_mode()
        inst.exit_initialization_mode()
        inst.do_step(0.0, 1e-3)
        inst.free()
    assert folder.exists()  # closing does not delete a folder the caller gave
    shutil.rmtree(folder)
