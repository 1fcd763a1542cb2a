"""Jobs: the job function shared by the in-process pool and Celery, artifact storage, dispatch and recovery."""
