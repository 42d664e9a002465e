"""``openapi/slicer-result.schema.json``: generated from the models, published in OpenAPI, and
every result of the CLI and the API matches it (and a broken one does not)."""

from __future__ import annotations

import copy
import json
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from jsonschema import Draft202012Validator

from service import openapi
from service.api.result_models import ResultDocument
from service.cli import main
from slicer_core.export import SCHEMA, result_to_json
from slicer_core.parameters import MESH_METHOD, ResolvedParameters
from slicer_core.result import Contour, Layer, LayerError, SliceMetrics, SliceResult
from tests.result_schema import (
    HOW_TO_FIX,
    SCHEMA_PATH,
    ResultChecker,
    ResultSchemaError,
    check_document,
)
from tests.service.conftest import Live, cylinder, live_server, server_settings


def test_committed_result_schema_matches_the_models() -> None:
    committed = SCHEMA_PATH.read_text()
    assert committed == openapi.render_result_schema(), (
        "openapi/slicer-result.schema.json drifted from service/api/result_models.py: "
        "run python -m service.openapi"
    )


def test_the_schema_is_json_schema_2020_12() -> None:
    schema = json.loads(SCHEMA_PATH.read_text())
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    Draft202012Validator.check_schema(schema)
    assert schema["properties"]["schema"]["const"] == SCHEMA
    parameters = schema["$defs"]["ResultParameters"]["properties"]
    for name in ("method", "contour"):  # a mesh's exact sections name themselves
        assert MESH_METHOD in parameters[name]["enum"]


def test_the_result_route_documents_the_same_model() -> None:
    """getJobResult's 200 is the result model, and its definitions are the schema file's."""
    document = json.loads(openapi.DEFAULT_PATH.read_text())
    operation = document["paths"]["/v1/jobs/{job_id}/result"]["get"]
    content = operation["responses"]["200"]["content"]
    assert content == {
        "application/json": {"schema": {"$ref": "#/components/schemas/ResultDocument"}}
    }
    schema = json.loads(SCHEMA_PATH.read_text())
    definitions = {**schema["$defs"], "ResultDocument": _without(schema, "$defs", "$schema")}
    components = document["components"]["schemas"]
    for name, definition in definitions.items():
        published = json.loads(
            json.dumps(components[name]).replace("#/components/schemas/", "#/$defs/")
        )
        # 0 == 0.0 (FastAPI writes bounds as floats); it leaves out defaults of responses
        assert published == _no_defaults(definition), name


def test_binary_results_are_declared_as_binary_strings() -> None:
    """Each result route's 200: the JSON is the result model (a layer's points their own
    model), every other format bytes."""
    document = json.loads(openapi.DEFAULT_PATH.read_text())
    binary = {"type": "string", "format": "binary"}
    routes = {
        path: item["get"]["responses"]["200"]["content"]
        for path, item in document["paths"].items()
        if path.startswith("/v1/jobs/{job_id}/")
        and "get" in item
        and path != "/v1/jobs/{job_id}/events"
    }
    assert {"/v1/jobs/{job_id}/result.{format}", "/v1/jobs/{job_id}/layers/{index}.svg"} <= set(
        routes
    )
    media_types = set()
    for path, content in routes.items():
        for media_type, declared in content.items():
            media_types.add(media_type)
            expected = _JSON.get(path, _DOCUMENT) if media_type == "application/json" else binary
            assert declared == {"schema": expected}, (path, media_type)
    assert {"image/svg+xml", "text/plain", "model/3mf", "application/zip"} <= media_types


_DOCUMENT = {"$ref": "#/components/schemas/ResultDocument"}
# the JSON of the routes that are not the result document
_JSON = {
    "/v1/jobs/{job_id}/layers/{index}/points": {"$ref": "#/components/schemas/LayerPointsPublic"}
}


def test_the_parameters_part_has_its_own_schema() -> None:
    document = json.loads(openapi.DEFAULT_PATH.read_text())
    body = document["paths"]["/v1/jobs"]["post"]["requestBody"]["content"]["multipart/form-data"]
    reference = body["schema"]["properties"]["parameters"]["$ref"]
    assert reference.startswith("#/components/schemas/")
    model = document["components"]["schemas"][reference.rsplit("/", 1)[1]]
    assert model["type"] == "object" and "layers" in model["properties"]
    assert body["encoding"] == {"parameters": {"contentType": "application/json"}}


def _no_defaults(node: Any) -> Any:
    if isinstance(node, dict):
        return {key: _no_defaults(value) for key, value in node.items() if key != "default"}
    return [_no_defaults(value) for value in node] if isinstance(node, list) else node


def _without(mapping: dict[str, Any], *keys: str) -> dict[str, Any]:
    return {key: value for key, value in mapping.items() if key not in keys}


def _result() -> SliceResult:
    """A result with every kind of value: a ring, a hole, an open curve, an unscored layer."""
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    hole = (square[::-1] * 0.5) + 0.5
    return SliceResult(
        parameters=ResolvedParameters(
            method="compound",
            layer_thickness=0.5,
            build_direction=(0.0, 0.0, 1.0),
            column_radius=0.1,
            cluster_distance=0.2,
            neighbors=12,
            stop_distance=0.05,
            point_spacing=0.04,
            section_band=0.5,
        ),
        layers=(
            Layer(
                index=0,
                z=0.25,
                points=40,
                contours=(
                    Contour(points=square, closed=True, hole=False, area=4.0, class_points=30),
                    Contour(points=hole, closed=True, hole=True, area=-1.0, class_points=10),
                ),
                error=LayerError(mean=0.01, sum=0.4),
            ),
            Layer(
                index=1,
                z=0.75,
                points=3,
                contours=(
                    Contour(
                        points=square[:3],
                        closed=False,
                        hole=False,
                        area=0.0,
                        class_points=3,
                        reason="class has 3 points",
                    ),
                ),
                error=LayerError(mean=None, sum=None),
            ),
        ),
        metrics=SliceMetrics(
            layers=2, contours=3, cumulative_error=0.4, mean_error=0.01, unscored_layers=1
        ),
        warnings=("1 layer has open curves",),
    )


def _document() -> dict[str, Any]:
    source = {
        "format": "xyz",
        "kind": "cloud",
        "points": 43,
        "dropped": 1,
        "bounds": [[0, 0, 0], [2, 2, 1]],
    }
    text = result_to_json(_result(), source=source, seconds={"read": 0.1, "slice": 0.2})
    document: dict[str, Any] = json.loads(text)
    return document


def test_a_document_with_every_kind_of_value_matches() -> None:
    document = _document()
    check_document(document, "the writer's document")
    ResultDocument.model_validate(document)  # the models read it too
    check_document({**document, "source": None}, "a document without source")


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def change(document: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = document
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        if value is _DELETE:
            del node[int(last) if last.isdigit() else last]
        else:
            node[int(last) if last.isdigit() else last] = value

    return change


_DELETE = object()
BROKEN = {
    "another schema tag": (_set("schema", "slicer-result/2"), "$.schema"),
    "no layers": (_set("layers", _DELETE), "$"),
    "a 3d contour point": (_set("layers.0.contours.0.points.0", [0, 0, 0]), "points[0]"),
    "closed as a string": (_set("layers.0.contours.0.closed", "yes"), "closed"),
    "a negative point count": (_set("layers.0.points", -1), "layers[0].points"),
    "a float index": (_set("layers.1.index", 1.5), "layers[1].index"),
    "no error figures": (_set("layers.0.error", _DELETE), "layers[0]"),
    "a numeric warning": (_set("warnings.0", 3), "warnings[0]"),
    "an unknown method": (_set("parameters.method", "magic"), "parameters.method"),
    "a 2d bound": (_set("source.bounds.0", [0, 0]), "source.bounds[0]"),
    "no quality": (_set("layers.1.quality", _DELETE), "layers[1]"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_broken_document_is_refused(case: str) -> None:
    change, where = BROKEN[case]
    document = copy.deepcopy(_document())
    change(document)
    with pytest.raises(ResultSchemaError, match="does not match") as raised:
        check_document(document, case)
    assert where in str(raised.value)


def test_an_undeclared_key_is_refused_with_what_to_do() -> None:
    """The published schema lets clients meet new keys; the tests refuse undeclared ones."""
    document = _document()
    document["layers"][0]["contours"][0]["colour"] = "red"
    with pytest.raises(ResultSchemaError, match="colour") as raised:
        check_document(document, "a document with a new key")
    assert HOW_TO_FIX in str(raised.value)
    published = Draft202012Validator(json.loads(SCHEMA_PATH.read_text()))
    assert published.is_valid(document)


def test_the_tree_check_finds_a_broken_file_and_skips_other_json() -> None:
    checker = ResultChecker()
    with tempfile.TemporaryDirectory() as folder:  # outside pytest's folders, which are checked
        root = Path(folder)
        good = _document()
        (root / "a").mkdir()
        (root / "a" / "result.json").write_text(json.dumps(good))
        (root / "other.json").write_text('{"schema": "something-else", "layers": 3}')
        checker.check_tree(root)
        assert checker.documents == 1
        broken = {**good, "metrics": {"layers": 2}}
        (root / "b.json").write_text(json.dumps(broken, indent=2))
        with pytest.raises(ResultSchemaError, match=r"b\.json does not match"):
            checker.check_tree(root)
        (root / "b.json").write_text('{"schema": "slicer-result/1", "layers": [NaN]}')
        with pytest.raises(ResultSchemaError, match="not JSON"):
            checker.check_tree(root)


def test_a_fetched_broken_result_fails_the_test() -> None:
    """The session hook checks what httpx receives: a tampered result on disk is caught."""
    with tempfile.TemporaryDirectory() as folder:  # not a pytest folder: the tree check skips it
        root = Path(folder)
        with live_server(server_settings(root / "data")) as live:
            job_id = _run_job(live, cylinder(root / "cylinder.xyz"))
            ok = live.client.get(f"/v1/jobs/{job_id}/result")
            assert ok.status_code == 200  # checked by the hook, and it passed
            (result,) = (root / "data").rglob("result.json")
            document = json.loads(result.read_text())
            del document["layers"][0]["quality"]
            result.write_text(json.dumps(document))
            with pytest.raises(ResultSchemaError, match=r"layers\[0\]"):
                live.client.get(
                    f"/v1/jobs/{job_id}/result", headers={"Accept-Encoding": "identity"}
                )


def _run_job(live: Live, cloud: Path) -> str:
    response = live.submit(cloud, '{"layers": 4}')
    assert response.status_code == 202, response.text
    job_id: str = response.json()["id"]
    assert live.wait(job_id)["status"] == "succeeded"
    return job_id


REAL_FILES = [
    ("pcl-milk.pcd", ["--layers", "12"]),  # one-sided scan: open curves with reasons
    ("featuretype.stl", ["--layers", "8"]),  # a part with through-holes
    ("lidar-simple.las", ["--layers", "4"]),  # terrain, large offsets
    ("teapot.obj", ["--layers", "10", "--build-direction", "0,1,0"]),
]


@pytest.mark.data
@pytest.mark.parametrize(("name", "options"), REAL_FILES, ids=[name for name, _ in REAL_FILES])
def test_real_files_through_the_cli_match_the_schema(
    shared_data: Path, tmp_path: Path, name: str, options: list[str]
) -> None:
    output = tmp_path / f"{name}.json"
    assert main(["slice", str(shared_data / name), "-o", str(output), "--quiet", *options]) == 0
    document = json.loads(output.read_text())
    check_document(document, output.name)
    assert document["layers"] and document["source"]["points"] > 0
