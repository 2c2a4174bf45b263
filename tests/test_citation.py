"""``CITATION.cff`` is a valid Citation File Format 1.2.0 file for the
software, with the model's papers and the solver libraries as references,
and the README's "Citing" section gives the same DOIs."""
from __future__ import annotations

import re
from pathlib import Path

import yaml

import problems
from problems.granular.app.outputs import REFERENCES

ROOT = Path(__file__).resolve().parents[1]
DOI = re.compile(r"10\.\d{4,9}/[^\s,;)>]+")


def citation() -> dict:
    return yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))


def citing_section() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("\n## Citing\n")
    end = text.index("\n## ", start + 1)
    return text[start:end]


def test_citation_cff_has_the_keys_cff_1_2_0_requires():
    cff = citation()
    assert cff["cff-version"] == "1.2.0"
    for key in ("message", "title", "authors"):
        assert cff[key], key
    assert cff["type"] == "software" and cff["version"] == problems.__version__
    assert all("name" in a or "family-names" in a for a in cff["authors"])
    for ref in cff["references"]:
        assert ref["type"] and ref["title"] and ref["authors"], ref.get("title")
        assert all("name" in a or "family-names" in a for a in ref["authors"])
        if "doi" in ref:
            assert DOI.fullmatch(str(ref["doi"])), ref["doi"]


def test_the_references_are_the_model_and_the_solver_libraries():
    titles = " | ".join(ref["title"] for ref in citation()["references"])
    for words in ("Initiation of granular surface flows in a narrow channel",
                  "A constitutive law for dense granular flows", "SUNDIALS",
                  "scikit-SUNDAE", "PETSc/TAO Users Manual", "PETSc/TS"):
        assert words in titles, words


def test_the_readme_gives_the_same_dois_as_citation_cff():
    in_cff = {str(ref["doi"]) for ref in citation()["references"] if "doi" in ref}
    in_readme = {d.rstrip(".") for d in DOI.findall(citing_section())}
    assert in_cff == in_readme and len(in_cff) == 4
    assert "arXiv:1806.01437" in citing_section()


def test_the_netcdf_references_are_those_of_citation_cff():
    model = [ref for ref in citation()["references"] if "Jop" in
             [a.get("family-names") for a in ref["authors"]]]
    assert len(model) == 2
    for ref in model:
        assert ref["title"] in REFERENCES
        assert str(ref.get("doi", "")) in REFERENCES
