"""replay_runs.server_id and heartbeat_at: a replay whose server died is closed as interrupted

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17 17:10:00

"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

# revision identifiers, used by Alembic.
revision: str = '0006'
down_revision: str | Sequence[str] | None = '0005'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table('replay_runs') as batch:
        batch.add_column(sa.Column('server_id', sa.String(200), nullable=True))
        batch.add_column(sa.Column('heartbeat_at', sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('replay_runs') as batch:
        batch.drop_column('heartbeat_at')
        batch.drop_column('server_id')
