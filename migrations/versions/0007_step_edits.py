"""step_edits: the undo history of a demonstration's step edits

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-17 17:20:00

(0006 on branch ui-14, which has no 0005 yet: once merged beside 0005_training_runs_kind it
revises '0005'.)
"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

# revision identifiers, used by Alembic.
revision: str = '0007'
down_revision: str | Sequence[str] | None = '0006'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        'step_edits',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('demonstration_id', sa.Integer(), nullable=False),
        sa.Column('kind', sa.String(length=16), nullable=False),
        sa.Column('label', sa.String(length=200), nullable=False),
        sa.Column('undo', sa.JSON(), nullable=False),
        sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(['demonstration_id'], ['demonstrations.id'],
                                name=op.f('fk_step_edits_demonstration_id_demonstrations'),
                                ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_step_edits')),
    )
    with op.batch_alter_table('step_edits', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_step_edits_demonstration_id'), ['demonstration_id'],
                              unique=False)


def downgrade() -> None:
    with op.batch_alter_table('step_edits', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_step_edits_demonstration_id'))
    op.drop_table('step_edits')
