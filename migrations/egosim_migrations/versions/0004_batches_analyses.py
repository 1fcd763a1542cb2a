"""batches, batch_jobs, analyses; jobs.kind (retarget | analysis)

Revision ID: 0004
Revises: 0003
Create Date: 2027-02-20
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Not in batch mode (see 0002: on SQLite a batch copies and drops `jobs`, cascading into its children).
    # Existing rows are retarget jobs: the server default fills them in.
    op.add_column('jobs', sa.Column('kind', sa.String(length=16), server_default='retarget', nullable=False))

    op.create_table('batches',
    sa.Column('id', sa.String(length=32), nullable=False),
    sa.Column('lab_id', sa.String(length=32), nullable=False),
    sa.Column('batch_key', sa.String(length=64), nullable=False),
    sa.Column('session_ids', sa.JSON(), nullable=False),
    sa.Column('embodiments', sa.JSON(), nullable=False),
    sa.Column('modalities', sa.JSON(), nullable=True),
    sa.Column('options', sa.JSON(), nullable=False),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.Column('cancelled_at', sa.DateTime(), nullable=True),
    sa.ForeignKeyConstraint(['lab_id'], ['labs.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('lab_id', 'batch_key', name='uq_batches_lab_key')
    )
    with op.batch_alter_table('batches', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_batches_lab_id'), ['lab_id'], unique=False)

    op.create_table('batch_jobs',
    sa.Column('batch_id', sa.String(length=32), nullable=False),
    sa.Column('job_id', sa.String(length=32), nullable=False),
    sa.ForeignKeyConstraint(['batch_id'], ['batches.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['job_id'], ['jobs.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('batch_id', 'job_id')
    )
    with op.batch_alter_table('batch_jobs', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_batch_jobs_job_id'), ['job_id'], unique=False)

    op.create_table('analyses',
    sa.Column('job_id', sa.String(length=32), nullable=False),
    sa.Column('lab_id', sa.String(length=32), nullable=False),
    sa.Column('kind', sa.String(length=32), nullable=False),
    sa.Column('batch_id', sa.String(length=32), nullable=True),
    sa.Column('inputs', sa.JSON(), nullable=False),
    sa.Column('options', sa.JSON(), nullable=False),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.ForeignKeyConstraint(['batch_id'], ['batches.id'], ondelete='SET NULL'),
    sa.ForeignKeyConstraint(['job_id'], ['jobs.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['lab_id'], ['labs.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('job_id')
    )
    with op.batch_alter_table('analyses', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_analyses_lab_id'), ['lab_id'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('analyses', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_analyses_lab_id'))
    op.drop_table('analyses')
    with op.batch_alter_table('batch_jobs', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_batch_jobs_job_id'))
    op.drop_table('batch_jobs')
    with op.batch_alter_table('batches', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_batches_lab_id'))
    op.drop_table('batches')
    # Analysis jobs go with their kind (their analyses rows went above); then a plain DROP COLUMN, no rebuild.
    op.execute("DELETE FROM jobs WHERE kind = 'analysis'")
    op.drop_column('jobs', 'kind')
