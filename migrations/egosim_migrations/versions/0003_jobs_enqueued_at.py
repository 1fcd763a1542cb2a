"""jobs.enqueued_at: when a job's message was last handed to the broker

Revision ID: 0003
Revises: 0002
Create Date: 2027-02-10
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Not in batch mode (see 0002: on SQLite a batch copies and drops `jobs`, cascading into its children).
    # NULL means "at created_at": queued jobs left by older versions are re-sent once by the reconciler.
    op.add_column('jobs', sa.Column('enqueued_at', sa.DateTime(), nullable=True))


def downgrade() -> None:
    # A plain DROP COLUMN (SQLite >= 3.35 has it; no index or key uses the column), again without a batch rebuild.
    op.drop_column('jobs', 'enqueued_at')
