"""One word for a participant taking part: status "in_progress" (was "active").

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-21
"""

from __future__ import annotations

from alembic import op

revision = "0010"
down_revision = "0009"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.execute("UPDATE participants SET status = 'in_progress' WHERE status = 'active'")


def downgrade() -> None:
    op.execute("UPDATE participants SET status = 'active' WHERE status = 'in_progress'")
