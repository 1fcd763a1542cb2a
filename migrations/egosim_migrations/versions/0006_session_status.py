"""sessions.status: "processing" while a pose job turns uploaded videos into the session's 3D file, else "ready"

Revision ID: 0006
Revises: 0005
Create Date: 2027-03-02
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None


def upgrade() -> None:
    # every session uploaded before is a keypoint session whose file is stored: "ready"
    op.add_column('sessions', sa.Column('status', sa.String(length=16), server_default='ready', nullable=False))


def downgrade() -> None:
    op.drop_column('sessions', 'status')
