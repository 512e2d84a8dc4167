"""What the FMI 3.0 description generator refuses (it translates only what it
knows, never drops a construct), and the build's refusal of an --out folder
it cannot write."""
from __future__ import annotations

import argparse
import re

import pytest

import fmu.build as fb
from fmu.model_description import fmi3_model_description

XML = fb.MODEL_DESCRIPTION.read_text()


@pytest.mark.parametrize("edit, what", [
    (lambda x: x.replace("<CoSimulation ", "<CoSimulation madeUpCapability=\"true\" ", 1),
     "<CoSimulation madeUpCapability=...>"),
    (lambda x: x.replace("</CoSimulation>", "<Extra/></CoSimulation>", 1),
     "<CoSimulation> content other than <SourceFiles>"),
    (lambda x: x.replace('name="m" ', 'name="m" canHandleMultipleSetPerTimeInstant="true" ', 1),
     "variable 'm' attributes ['canHandleMultipleSetPerTimeInstant']"),
    (lambda x: x.replace("<ModelStructure>", "<ModelStructure><DiscreteStates/>", 1),
     "<ModelStructure><DiscreteStates>"),
    (lambda x: x.replace("<ModelVariables>", "<TypeDefinitions/><ModelVariables>", 1),
     "<TypeDefinitions>"),
    (lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="2.0" madeUp="1"', 1),
     "<fmiModelDescription> attributes ['madeUp']"),
])
def test_a_construct_without_translation_is_named(edit, what):
    changed = edit(XML)
    assert changed != XML
    with pytest.raises(ValueError, match=f"modelDescription.xml: {re.escape(what)} "
                                         "has no FMI 3.0 translation here"):
        fmi3_model_description(changed)


def test_an_fmi1_description_is_refused():
    with pytest.raises(ValueError, match="fmiVersion = '1.0', expected '2.0'"):
        fmi3_model_description(XML.replace('fmiVersion="2.0"', 'fmiVersion="1.0"', 1))


def test_build_refuses_an_out_folder_it_cannot_write(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(fb.os, "access", lambda path, mode: False)
    args = argparse.Namespace(out=tmp_path / "fmu", sanitize=False, fmi_version=2)
    assert fb.main(args) == 2
    assert f"{tmp_path} is not writable" in capsys.readouterr().err


def test_the_dependencies_kind_is_carried_over():
    """FMI 2.0's dependenciesKind of an unknown keeps its value in FMI 3.0 (the
    same attribute on <Output>), next to its dependencies as value references."""
    import xml.etree.ElementTree as ET
    changed = XML.replace('<Unknown index="1" dependencies="1"/>',
                          '<Unknown index="1" dependencies="1" dependenciesKind="constant"/>', 1)
    assert changed != XML
    root = ET.fromstring(XML)
    vr_of_x = next(sv.get("valueReference") for sv in root.iter("ScalarVariable"))
    out = ET.fromstring(fmi3_model_description(changed)).find("ModelStructure")
    first = out[0]
    assert (first.tag, first.get("valueReference"), first.get("dependencies"),
            first.get("dependenciesKind")) == ("Output", vr_of_x, vr_of_x, "constant")
    assert all(u.get("dependenciesKind") is None for u in out[1:])


def test_build_refuses_an_out_below_a_file(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    args = argparse.Namespace(out=tmp_path / "f" / "fmu", sanitize=False, fmi_version=2)
    assert fb.main(args) == 2
    assert f"{tmp_path / 'f'} is a file, not a folder" in capsys.readouterr().err
