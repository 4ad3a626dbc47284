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
