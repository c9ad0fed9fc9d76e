"""The ``pastel`` parser in this process: the renamed nightly command and the ``pastel bench`` table (no
pipeline runs; ``test_cli.py`` runs the CLI as a user does)."""

import importlib
import json

import pytest

import flows.cli
from flows.benches import BENCHES
from flows.cli import main, parse_args
from flows.commands import COMMANDS

NIGHTLY = ["data/dycheck", "--out", "nightly", "--dataset", "nsff", "--tolerance", "psnr=0.3", "--workers", "2"]


def test_pastel_benchmark_parses_as_nightly_after_one_deprecation_line(capsys):
    nightly = parse_args(["nightly", *NIGHTLY])
    assert capsys.readouterr().err == ""
    old = parse_args(["benchmark", *NIGHTLY])
    assert capsys.readouterr().err == "pastel benchmark is deprecated: use pastel nightly\n"
    assert old == nightly and old.command == "nightly"
    assert "nightly" in COMMANDS and "benchmark" not in COMMANDS


def test_bench_names_are_the_table_and_each_names_a_benchmark():
    for name in BENCHES:
        assert parse_args(["bench", name]).name == name
    with pytest.raises(SystemExit):
        parse_args(["bench", "nightly"])
    assert "pastel bench {" + ",".join(BENCHES) + "}" in flows.cli.__doc__  # the usage lists every one
    for name in BENCHES:
        assert callable(getattr(importlib.import_module(f"bench.{name}"), f"bench_{name}")), name


def test_bench_prints_its_benchmark_as_json(monkeypatch, capsys):
    seen = []

    def fake(args):
        seen.append(args.name)
        return {"benchmark": "raster", "n": 1}

    monkeypatch.setitem(BENCHES, "raster", fake)
    assert main(["bench", "raster"]) == 0
    assert seen == ["raster"]
    assert capsys.readouterr().out == json.dumps({"benchmark": "raster", "n": 1}, indent=2) + "\n"
