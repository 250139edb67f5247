# The study server. Migrations run on start (`python -m app serve`).
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    STUDY_HOST=0.0.0.0 STUDY_PORT=8000 STUDY_CACHE_DIR=/app/data/cache
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY app ./app
COPY planners ./planners
COPY migrations ./migrations
COPY static ./static
RUN pip install --no-cache-dir -e ".[postgres]"
# Decimate the robot meshes at build time so the first start is fast.
RUN python -c "from planners.meshes import robot_visuals; robot_visuals()"
EXPOSE 8000
VOLUME ["/app/data"]
CMD ["python", "-m", "app", "serve"]
