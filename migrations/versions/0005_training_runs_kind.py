"""training_runs.kind: what a run trains (one kind per learned skill)

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-17 17:00:00

"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

# revision identifiers, used by Alembic.
revision: str = '0005'
down_revision: str | Sequence[str] | None = '0004'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table('training_runs') as batch:
        batch.add_column(sa.Column('kind', sa.String(32), server_default='graspnet', nullable=False))


def downgrade() -> None:
    with op.batch_alter_table('training_runs') as batch:
        batch.drop_column('kind')
