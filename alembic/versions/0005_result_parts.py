"""jobs.result_parts: a few facts about the result's large parts (which plots and downloads a
job page shows), so that pages never read ``series`` or ``gains``; filled for earlier results

Revision ID: 0005_result_parts
Revises: 0004_studies
Create Date: 2026-12-17
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op
from app.db.summary import result_parts

revision = "0005_result_parts"
down_revision = "0004_studies"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("result_parts", sa.JSON(none_as_null=True), nullable=True))
    jobs = sa.table(
        "jobs",
        sa.column("id", sa.String),
        sa.column("result", sa.JSON),
        sa.column("result_parts", sa.JSON(none_as_null=True)),
    )
    conn = op.get_bind()
    ids = conn.execute(sa.select(jobs.c.id).where(jobs.c.result.is_not(None))).scalars().all()
    for job_id in ids:  # one result in memory at a time
        result = conn.execute(sa.select(jobs.c.result).where(jobs.c.id == job_id)).scalar()
        if isinstance(result, dict):
            conn.execute(jobs.update().where(jobs.c.id == job_id).values(result_parts=result_parts(result)))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("result_parts")
