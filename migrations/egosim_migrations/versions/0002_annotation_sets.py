"""annotation sets and events; jobs.coding_id

Revision ID: 0002
Revises: 0001
Create Date: 2027-01-20
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('annotation_sets',
    sa.Column('id', sa.String(length=32), nullable=False),
    sa.Column('lab_id', sa.String(length=32), nullable=False),
    sa.Column('session_id', sa.String(length=32), nullable=False),
    sa.Column('job_id', sa.String(length=32), nullable=True),
    sa.Column('source', sa.String(length=16), nullable=False),
    sa.Column('format', sa.String(length=64), nullable=False),
    sa.Column('fps', sa.Float(), nullable=True),
    sa.Column('duration_s', sa.Float(), nullable=True),
    sa.Column('meta', sa.JSON(), nullable=False),
    sa.Column('files', sa.JSON(), nullable=False),
    sa.Column('summary', sa.JSON(), nullable=False),
    sa.Column('upload_key', sa.String(length=64), nullable=True),
    sa.Column('storage_key', sa.String(length=200), nullable=True),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.ForeignKeyConstraint(['job_id'], ['jobs.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['lab_id'], ['labs.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['session_id'], ['sessions.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('session_id', 'upload_key', name='uq_annotation_sets_session_upload')
    )
    with op.batch_alter_table('annotation_sets', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_annotation_sets_job_id'), ['job_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_annotation_sets_lab_id'), ['lab_id'], unique=False)
        batch_op.create_index('ix_annotation_sets_session_created', ['session_id', 'created_at'], unique=False)

    op.create_table('annotation_events',
    sa.Column('id', sa.Integer(), autoincrement=True, nullable=False),
    sa.Column('set_id', sa.String(length=32), nullable=False),
    sa.Column('lab_id', sa.String(length=32), nullable=False),
    sa.Column('kind', sa.String(length=16), nullable=False),
    sa.Column('limb', sa.String(length=4), nullable=False),
    sa.Column('location', sa.String(length=8), nullable=True),
    sa.Column('region', sa.String(length=16), nullable=True),
    sa.Column('path', sa.JSON(), nullable=False),
    sa.Column('onset_s', sa.Float(), nullable=False),
    sa.Column('offset_s', sa.Float(), nullable=False),
    sa.Column('duration_s', sa.Float(), nullable=False),
    sa.Column('data', sa.JSON(), nullable=False),
    sa.ForeignKeyConstraint(['lab_id'], ['labs.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['set_id'], ['annotation_sets.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id')
    )
    with op.batch_alter_table('annotation_events', schema=None) as batch_op:
        batch_op.create_index('ix_annotation_events_lab_limb', ['lab_id', 'limb'], unique=False)
        batch_op.create_index('ix_annotation_events_set_limb', ['set_id', 'limb', 'onset_s'], unique=False)
        batch_op.create_index('ix_annotation_events_set_onset', ['set_id', 'onset_s'], unique=False)
        batch_op.create_index('ix_annotation_events_set_region', ['set_id', 'region', 'onset_s'], unique=False)

    # Not in batch mode: on SQLite that would copy and DROP `jobs`, and with foreign keys on the drop cascades
    # into reports, artifacts and annotations. ADD COLUMN with an inline REFERENCES works on SQLite and PostgreSQL.
    if 'coding_id' in {c['name'] for c in sa.inspect(op.get_bind()).get_columns('jobs')}:
        return  # left by a SQLite downgrade (see below)
    op.add_column('jobs', sa.Column('coding_id', sa.String(length=32),
                                    sa.ForeignKey('annotation_sets.id'), nullable=True),
                  inline_references=True)


def downgrade() -> None:
    bind = op.get_bind()
    if bind.dialect.name == 'sqlite':
        # SQLite cannot drop a column a foreign key uses, and rebuilding `jobs` would cascade (see upgrade):
        # the column stays, unused at 0001, and a later upgrade keeps it.
        op.execute('UPDATE jobs SET coding_id = NULL')
    else:
        op.drop_column('jobs', 'coding_id')
    with op.batch_alter_table('annotation_events', schema=None) as batch_op:
        batch_op.drop_index('ix_annotation_events_set_region')
        batch_op.drop_index('ix_annotation_events_set_onset')
        batch_op.drop_index('ix_annotation_events_set_limb')
        batch_op.drop_index('ix_annotation_events_lab_limb')

    op.drop_table('annotation_events')
    with op.batch_alter_table('annotation_sets', schema=None) as batch_op:
        batch_op.drop_index('ix_annotation_sets_session_created')
        batch_op.drop_index(batch_op.f('ix_annotation_sets_lab_id'))
        batch_op.drop_index(batch_op.f('ix_annotation_sets_job_id'))

    op.drop_table('annotation_sets')
