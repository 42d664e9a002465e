"""Create the store's tables once, also when several processes start at the same time."""

from __future__ import annotations

from sqlalchemy import Engine, text

from service.store.tables import metadata

# Any fixed number: the PostgreSQL advisory lock that serialises schema creation.
_SCHEMA_LOCK = 0x51_1CE5


def create_schema(engine: Engine) -> None:
    """``CREATE TABLE IF NOT EXISTS`` for every table.

    On PostgreSQL two processes creating the same table at once make one fail (the
    catalog's unique index), so creation holds a transaction-scoped advisory lock.
    """
    if engine.dialect.name != "postgresql":
        metadata.create_all(engine)
        return
    with engine.begin() as conn:
        conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _SCHEMA_LOCK})
        metadata.create_all(conn)
