"""The OpenAPI document of the running API types the result route with ``ResultDocument``."""

from __future__ import annotations

import httpx

from app.schemas import ResultDocument


def test_result_route_declares_the_result_document(client: httpx.Client) -> None:
    spec = client.get("/openapi.json").json()
    ok = spec["paths"]["/api/v1/jobs/{job_id}/result"]["get"]["responses"]["200"]
    assert ok["content"]["application/json"]["schema"] == {"$ref": "#/components/schemas/ResultDocument"}
    schema = spec["components"]["schemas"]["ResultDocument"]
    assert {"status", "controller", "payload_mode"} <= set(schema["required"])
    assert set(ResultDocument.model_fields) <= set(schema["properties"])
    assert schema["properties"]["verification"]["anyOf"][0] == {"$ref": "#/components/schemas/NominalVerification"}


def _ref(schema: dict) -> str:
    """The component a (possibly nullable) property refers to."""
    for s in schema.get("anyOf", [schema]):
        if "$ref" in s:
            return s["$ref"].rsplit("/", 1)[1]
    raise AssertionError(f"no $ref in {schema}")


def test_the_gain_table_verification_and_study_table_are_named_typed_schemas(client: httpx.Client) -> None:
    spec = client.get("/openapi.json").json()
    schemas = spec["components"]["schemas"]
    gains = spec["paths"]["/api/v1/jobs/{job_id}/gains"]["get"]["responses"]["200"]["content"]
    assert gains["application/json"]["schema"] == {"$ref": "#/components/schemas/GainTableDocument"}
    assert gains["text/csv"]["schema"] == {"type": "string"}
    table = schemas["GainTableDocument"]
    required = {"dof", "coordinates", "sign", "R", "basis", "time", "coefficients", "u_ff", "x_ref", "payload_kg"}
    assert required <= set(table["required"])
    assert table["properties"]["coefficients"]["items"] == {"type": "array", "items": {"type": "number"}}
    assert _ref(table["properties"]["sampled"]) == "SampledLoop"

    result = schemas["ResultDocument"]["properties"]
    assert (_ref(result["gains"]), _ref(result["series"]), _ref(result["robust"])) == (
        "GainTableDocument",
        "Series",
        "RobustReport",
    )
    verification = schemas[_ref(result["verification"])]["properties"]
    for name in ("max_tracking_error", "max_torque_violation", "max_spectral_radius", "rate_hz", "tolerance"):
        assert {"type": "number"} in verification[name]["anyOf"], name
    assert verification["utilisation"]["items"] == {"$ref": "#/components/schemas/UtilisationRow"}
    assert _ref(schemas["RobustReport"]["properties"]["scenarios"]["items"]) == "RobustScenario"
    assert schemas["Series"]["properties"]["q"]["items"] == {"type": "array", "items": {"type": "number"}}

    study = spec["paths"]["/api/v1/studies/{study_id}/table"]["get"]["responses"]["200"]["content"]
    assert study["application/json"]["schema"] == {"$ref": "#/components/schemas/StudyView"}
    points = schemas["StudyView"]["properties"]["points"]
    assert points["items"] == {"$ref": "#/components/schemas/StudyPointView"}
    row = schemas["StudyPointView"]["properties"]
    assert {"index", "values", "job_id", "status", "dlcc_kg", "open_loop_dlcc_kg", "verified", "binding"} <= set(row)
