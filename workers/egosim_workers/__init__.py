"""Celery workers of egosim: the Celery app (`celery_app`) and thin tasks that take job ids (`tasks`)."""
