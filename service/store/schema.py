"""Create the store's tables once, also when several processes start at the same time."""

from __future__ import annotations

from sqlalchemy import Connection, Engine, inspect, text
from sqlalchemy.exc import DBAPIError
from sqlalchemy.schema import CreateColumn

from service.store.tables import metadata

# Any fixed number: the PostgreSQL advisory lock that serialises schema creation.
_SCHEMA_LOCK = 0x51_1CE5


def create_schema(engine: Engine) -> None:
    """``CREATE TABLE IF NOT EXISTS`` for every table, then `add_missing_columns`.

    On PostgreSQL two processes creating the same table at once make one fail (the
    catalog's unique index), so creation holds a transaction-scoped advisory lock.
    """
    if engine.dialect.name != "postgresql":
        metadata.create_all(engine)
        add_missing_columns(engine)
        return
    with engine.begin() as conn:
        conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _SCHEMA_LOCK})
        metadata.create_all(conn)
        _add_columns(conn)


def add_missing_columns(engine: Engine) -> None:
    """Add the nullable columns a store made by an older version lacks (``ALTER TABLE
    ... ADD COLUMN``), so that an upgraded service opens its existing database.

    Only nullable columns are ever added this way (old rows read them as NULL). On
    SQLite another process may add the same column first: that is not an error.
    """
    for _ in range(3):
        try:
            with engine.begin() as conn:
                _add_columns(conn)
            return
        except DBAPIError as error:
            if "duplicate column" not in str(error).lower():
                raise


def _add_columns(conn: Connection) -> None:
    inspector = inspect(conn)
    for table in metadata.sorted_tables:
        present = {column["name"] for column in inspector.get_columns(table.name)}
        for column in table.columns:
            if column.name in present:
                continue
            if not column.nullable:
                raise RuntimeError(f"cannot add the required column {table.name}.{column.name}")
            definition = CreateColumn(column).compile(dialect=conn.dialect)
            conn.execute(text(f"ALTER TABLE {table.name} ADD COLUMN {definition}"))
