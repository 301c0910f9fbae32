"""socplan's I/O layer: the CLI, the FastAPI service, the MAVLink link, storage, the executor."""
