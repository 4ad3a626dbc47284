"""studies and study_points: parameter studies expanded into ordinary jobs

A ``studies`` row holds the base document and the axes; each ``study_points`` row names the
axis values of one point and the job that computes it.

Revision ID: 0004_studies
Revises: 0003_result_summary
Create Date: 2026-12-17
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op
from app.db.models import UTCDateTime

revision = "0004_studies"
down_revision = "0003_result_summary"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "studies",
        sa.Column("id", sa.String(36), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False, server_default=""),
        sa.Column("spec", sa.JSON(), nullable=False),
        sa.Column("total", sa.Integer(), nullable=False),
        sa.Column("cancel_requested", sa.Boolean(), nullable=False, server_default=sa.false()),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("updated_at", UTCDateTime(), nullable=False),
    )
    op.create_index("ix_studies_created", "studies", ["created_at"])
    op.create_table(
        "study_points",
        sa.Column("study_id", sa.String(36), sa.ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("index", sa.Integer(), primary_key=True),
        sa.Column("values", sa.JSON(), nullable=False),
        sa.Column("job_id", sa.String(36), sa.ForeignKey("jobs.id", ondelete="CASCADE"), nullable=False, unique=True),
    )


def downgrade() -> None:
    op.drop_table("study_points")
    op.drop_index("ix_studies_created", table_name="studies")
    op.drop_table("studies")
