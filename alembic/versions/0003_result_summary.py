"""jobs.result_summary: the result document without its large parts (series, gains)

Pages and listings read this column; the full ``result`` is read only by the routes that serve
the large parts.

Revision ID: 0003_result_summary
Revises: 0002_deployments
Create Date: 2026-12-15
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op
from app.db.repo import result_summary

revision = "0003_result_summary"
down_revision = "0002_deployments"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("result_summary", sa.JSON(none_as_null=True), nullable=True))
    jobs = sa.table(
        "jobs",
        sa.column("id", sa.String),
        sa.column("result", sa.JSON),
        sa.column("result_summary", sa.JSON(none_as_null=True)),
    )
    conn = op.get_bind()
    rows = conn.execute(sa.select(jobs.c.id, jobs.c.result).where(jobs.c.result.is_not(None))).all()
    for job_id, result in rows:
        if isinstance(result, dict):
            conn.execute(
                jobs.update().where(jobs.c.id == job_id).values(result_summary=result_summary(result))
            )


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("result_summary")
