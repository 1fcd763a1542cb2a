"""Labs and their API keys. A key is shown once when made; only its sha256 and a short prefix are stored."""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import timedelta

from sqlalchemy import select
from sqlalchemy.orm import Session

from egosim.db.models import ApiKey, Lab, utcnow
from egosim.errors import InputError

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


def authenticate(db: Session, key: str | None) -> Lab | None:
    """The lab a presented key belongs to, or None for a missing, unknown or revoked key."""
    if not key or len(key) > 200:
        return None
    record = db.scalar(select(ApiKey).where(ApiKey.key_hash == hash_key(key), ApiKey.revoked_at.is_(None)))
    if record is None:
        return None
    now = utcnow()
    if record.last_used_at is None or now - record.last_used_at > timedelta(minutes=1):  # not a write per request
        record.last_used_at = now
    return record.lab
