"""Opening FMUs: every bad input gets one clear error, and a good FMU opens once."""

from __future__ import annotations

import re
import shutil
import zipfile

import pytest

from pyco.fmi import FMU, FMUFormatError, MissingInterfaceError, UnknownVariableError


def _rewrite(src, dst, edit_xml=None, drop=lambda name: False):
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for item in a.infolist():
            if drop(item.filename):
                continue
            data = a.read(item.filename)
            if item.filename == "modelDescription.xml" and edit_xml:
                data = edit_xml(data.decode()).encode()
            b.writestr(item, data)
    return dst


def test_missing_file(tmp_path):
    with pytest.raises(FMUFormatError, match="no such file"):
        FMU(tmp_path / "nope.fmu")


def test_not_a_zip(tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_text("this is not an FMU")
    with pytest.raises(FMUFormatError, match="not a zip archive"):
        FMU(bad)


def test_truncated_fmu(dfjm_fmu, tmp_path):
    bad = tmp_path / "cut.fmu"
    bad.write_bytes(dfjm_fmu.read_bytes()[:5000])
    with pytest.raises(FMUFormatError):
        FMU(bad)


def test_zip_without_model_description(dfjm_fmu, tmp_path):
    bad = _rewrite(dfjm_fmu, tmp_path / "nomd.fmu", drop=lambda n: n == "modelDescription.xml")
    with pytest.raises(FMUFormatError, match="no modelDescription.xml"):
        FMU(bad)


def test_model_exchange_only_opens_as_me_and_refuses_cs_clearly(dfjm_fmu, tmp_path):
    me = _rewrite(dfjm_fmu, tmp_path / "me.fmu",
                  edit_xml=lambda x: re.sub(r"<CoSimulation.*?</CoSimulation>", "", x, flags=re.S))
    with FMU(me) as fmu:
        assert fmu.interface == "me"
    with pytest.raises(FMUFormatError, match="no Co-Simulation interface.*--interface me") as err:
        FMU(me, interface="cs")
    assert isinstance(err.value, MissingInterfaceError) and err.value.interface == "cs"  # what was asked for


@pytest.mark.parametrize("version, words", [("1.0", "FMI 1.0"), ("3.0", "cannot read modelDescription.xml")])
def test_other_fmi_versions(dfjm_fmu, tmp_path, version, words):
    other = _rewrite(dfjm_fmu, tmp_path / "v.fmu", edit_xml=lambda x: x.replace('fmiVersion="2.0"', f'fmiVersion="{version}"'))
    with pytest.raises(FMUFormatError, match=words):
        FMU(other)


def test_no_binary_for_this_platform_offers_to_compile(pendulum_fmu, tmp_path):
    nobin = _rewrite(pendulum_fmu, tmp_path / "nobin.fmu", drop=lambda n: n.startswith("binaries/"))
    with pytest.raises(FMUFormatError, match="no binary for linux64.*compile_sources=True"):
        FMU(nobin)
    if shutil.which("cmake") is None:
        pytest.skip("compiling from sources needs cmake")
    fmu = FMU(nobin, compile_sources=True)
    inst = fmu.instantiate()
    inst.setup_experiment()
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()
    inst.do_step(0.0, 0.01)
    assert inst.get_real([fmu.variable("phi").value_reference])[0] != 0.5  # it moved
    inst.free()
    fmu.close()


def test_unknown_variable_lists_names_and_suggests(dfjm_fmu):
    fmu = FMU(dfjm_fmu)
    with pytest.raises(UnknownVariableError) as err:
        fmu.variable("thetta")
    msg = str(err.value)
    assert "'thetta'" in msg and "did you mean theta" in msg and "alpha_dot" in msg
    fmu.close()


def test_extracted_once_and_cleaned_up(dfjm_fmu):
    fmu = FMU(dfjm_fmu)
    folder = fmu.unzip_dir
    assert (folder / "binaries" / "linux64" / "DFJM.so").exists()
    fmu.close()
    assert not folder.exists()


def test_the_default_experiment_as_numbers(dfjm_fmu, tmp_path):
    with FMU(dfjm_fmu) as fmu:  # the attributes as the model description has them
        e = fmu.experiment()
    assert (e.start, e.stop, e.step, e.tolerance) == (0.0, 15.0, 0.001, 1e-10)
    none = _rewrite(dfjm_fmu, tmp_path / "none.fmu", edit_xml=lambda x: re.sub(r"<DefaultExperiment[^>]*/>", "", x))
    with FMU(none) as fmu:
        e = fmu.experiment()
    assert (e.start, e.stop, e.step, e.tolerance) == (None, None, None, None)
    partial = _rewrite(dfjm_fmu, tmp_path / "partial.fmu",
                       edit_xml=lambda x: x.replace(' tolerance="1e-10"', "").replace('stepSize="0.001"', 'stepSize=""'))
    with FMU(partial) as fmu:
        e = fmu.experiment()
    assert (e.start, e.stop, e.step, e.tolerance) == (0.0, 15.0, None, None)
    for bad in ("0", "-1e-6", "nan", "inf"):  # no tolerance: every caller takes it as none declared
        odd = _rewrite(dfjm_fmu, tmp_path / f"tol{bad}.fmu", edit_xml=lambda x: x.replace('tolerance="1e-10"',
                                                                                           f'tolerance="{bad}"'))
        with FMU(odd) as fmu:
            assert fmu.experiment().tolerance is None
