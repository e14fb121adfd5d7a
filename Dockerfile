# The SITL stack in one image: the plant (python -m simulator), the flight controller
# (python -m firmware_py) and the ground-station CLI (python -m gcs / quad-gcs).
# docker-compose.yml runs one service per process from this image.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg

WORKDIR /app
# The dependencies (and the build backend) in a layer of their own, from pyproject.toml
# alone: an edit of the source rebuilds only the layers below, without downloading or
# installing them again.
COPY pyproject.toml /app/
RUN python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb')); \
print('\n'.join(p['build-system']['requires'] + p['project']['dependencies']))" \
        > /tmp/requirements.txt \
    && pip install -r /tmp/requirements.txt && rm /tmp/requirements.txt
COPY . /app
RUN pip install --no-deps --no-build-isolation . && useradd --create-home --uid 1000 quad
USER quad
WORKDIR /home/quad

CMD ["quadsitl", "--help"]
