"""A trial's table layout is called its block everywhere: trials.setup becomes trials.block.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15
"""

from __future__ import annotations

from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.alter_column("setup", new_column_name="block")


def downgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.alter_column("block", new_column_name="setup")
