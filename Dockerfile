# The study server, installed from its wheel. Migrations run on start (`python -m app serve`).
FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml README.md ./
COPY app ./app
COPY planners ./planners
COPY migrations ./migrations
COPY static ./static
COPY studies ./studies
COPY deploy ./deploy
RUN pip wheel --no-cache-dir --no-deps --wheel-dir /wheels .

FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    STUDY_HOST=0.0.0.0 STUDY_PORT=8000 STUDY_CACHE_DIR=/app/data/cache
WORKDIR /app
# Not editable: the package and its data (templates, static files, migrations) come from the wheel.
COPY --from=build /wheels /wheels
RUN pip install --no-cache-dir "$(echo /wheels/*.whl)[postgres]" && rm -r /wheels
# Decimate the robot meshes at build time (into STUDY_CACHE_DIR) so the first start is fast.
RUN python -c "from planners.meshes import robot_visuals; robot_visuals()"
EXPOSE 8000
VOLUME ["/app/data"]
CMD ["python", "-m", "app", "serve"]
