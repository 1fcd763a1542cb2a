"""Labs and their API keys. A key is shown once when made; only its sha256 and a short prefix are stored."""

from __future__ import annotations

import hashlib
import logging
import secrets
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import TYPE_CHECKING

from sqlalchemy import select, update
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from egosim.db.models import ApiKey, Lab, utcnow
from egosim.errors import InputError

if TYPE_CHECKING:
    from egosim.db.engine import Database

log = logging.getLogger("egosim.db")

KEY_PREFIX = "egk_"
SHOWN_PREFIX_LENGTH = 12


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode("utf-8", "surrogatepass")).hexdigest()


@dataclass(frozen=True)
class NewKey:
    key: str  # the secret, shown once
    id: str
    prefix: str
    lab: str


def get_or_create_lab(db: Session, name: str) -> Lab:
    name = name.strip()
    if not name or len(name) > 200:
        raise InputError("a lab name must be 1-200 characters; pass --lab NAME")
    lab = db.scalar(select(Lab).where(Lab.name == name))
    if lab is None:
        lab = Lab(name=name)
        db.add(lab)
        db.flush()
    return lab


def create_key(db: Session, lab_name: str, key_name: str = "") -> NewKey:
    lab = get_or_create_lab(db, lab_name)
    key = KEY_PREFIX + secrets.token_urlsafe(32)
    record = ApiKey(lab_id=lab.id, prefix=key[:SHOWN_PREFIX_LENGTH], key_hash=hash_key(key), name=key_name)
    db.add(record)
    db.flush()
    return NewKey(key=key, id=record.id, prefix=record.prefix, lab=lab.name)


def list_keys(db: Session, lab_name: str | None = None) -> list[dict[str, object]]:
    query = select(ApiKey, Lab.name).join(Lab).order_by(Lab.name, ApiKey.created_at)
    if lab_name:
        query = query.where(Lab.name == lab_name)
    return [
        {
            "id": key.id,
            "lab": lab,
            "prefix": key.prefix,
            "name": key.name,
            "created_at": key.created_at.isoformat(),
            "revoked": key.revoked_at is not None,
            "last_used_at": key.last_used_at.isoformat() if key.last_used_at else None,
        }
        for key, lab in db.execute(query).all()
    ]


def revoke_key(db: Session, key_id_or_prefix: str) -> ApiKey:
    """Revoke by id or by the shown prefix (which must then match exactly one key)."""
    matches = db.scalars(select(ApiKey).where((ApiKey.id == key_id_or_prefix) | (ApiKey.prefix == key_id_or_prefix))).all()
    if not matches:
        raise InputError(f"no API key with id or prefix {key_id_or_prefix!r}; see egosim keys list")
    if len(matches) > 1:
        raise InputError(f"prefix {key_id_or_prefix!r} matches {len(matches)} keys; revoke by id (egosim keys list)")
    key = matches[0]
    if key.revoked_at is None:
        key.revoked_at = utcnow()
    return key


#: a key's last_used_at is written at most this often (per key, per process): the API never writes per request
TOUCH_INTERVAL = timedelta(minutes=1)
_touched: dict[str, float] = {}  # key id -> monotonic time this process last touched it
_touched_lock = threading.Lock()


def authenticate(database: Database, key: str | None) -> Lab | None:
    """The lab a presented key belongs to, or None for a missing, unknown or revoked key.

    One short read in a session of its own (nothing is held after it, so a request that authenticated holds no
    connection while it waits for a thread), every time: revoking a key takes effect at the next request, in every
    process. `last_used_at` is touched at most once a minute, by `_touch` in its own short transaction.
    """
    if not key or len(key) > 200:
        return None
    with database.session() as db:
        row = db.execute(
            select(Lab, ApiKey.id, ApiKey.last_used_at).join(ApiKey, ApiKey.lab_id == Lab.id)
            .where(ApiKey.key_hash == hash_key(key), ApiKey.revoked_at.is_(None))
        ).first()
    if row is None:
        return None
    lab, key_id, last_used_at = row
    now = utcnow()
    if last_used_at is None or now - last_used_at > TOUCH_INTERVAL:
        _touch(database, key_id, now)
    return lab


def _touch(database: Database, key_id: str, now: datetime) -> None:
    """Record that a key was used: a conditional UPDATE by primary key in its own transaction, waiting at most
    ~250 ms for a lock (a busy database just skips it; it is bookkeeping, not security). WAL (SQLite) and MVCC
    (PostgreSQL) mean it never blocks readers."""
    clock = time.monotonic()
    with _touched_lock:
        if clock - _touched.get(key_id, -1e9) < TOUCH_INTERVAL.total_seconds():
            return  # this process touched it a moment ago (or is touching it now)
        if len(_touched) > 10_000:
            _touched.clear()
        _touched[key_id] = clock
    stale = (ApiKey.last_used_at.is_(None)) | (ApiKey.last_used_at < now - TOUCH_INTERVAL)
    sqlite = database.engine.dialect.name == "sqlite"
    try:
        with database.engine.connect() as conn:
            conn.exec_driver_sql("PRAGMA busy_timeout=250" if sqlite else "SET LOCAL lock_timeout = '250ms'")
            try:
                conn.execute(update(ApiKey).where(ApiKey.id == key_id, stale).values(last_used_at=now))
                conn.commit()
            finally:
                if sqlite:  # the connection goes back to the pool with the usual timeout
                    conn.rollback()
                    conn.exec_driver_sql("PRAGMA busy_timeout=30000")
                    conn.commit()
    except SQLAlchemyError as exc:
        log.info("last_used_at of key %s not recorded this time (%s)", key_id, type(exc).__name__)
