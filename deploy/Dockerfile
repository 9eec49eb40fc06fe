# syntax=docker/dockerfile:1
# One image for every lesc role: router, learner, planner, actor and evaluator (SPEC §5.16).
#
#   docker build -f deploy/Dockerfile -t lesc .          # from the repository root
#   docker run --rm lesc --help                          # the entrypoint is the `lesc` CLI
#   docker run --rm -p 7447:7447 lesc router --listen tcp/0.0.0.0:7447
#
# CPU only: the actors step MuJoCo on CPU and the default learner device is "cpu". No OpenGL
# libraries are needed (the Images view is rendered in numpy; only render_mode="rgb_array" needs GL).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app

# torch first, from the CPU wheel index, so that `pip install .` finds torch==2.13.0 already
# satisfied and never pulls a CUDA build from PyPI. Own layer: it changes less often than the code.
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0

# The package itself (non-editable). README.md is the project's readme in pyproject.toml.
COPY pyproject.toml README.md ./
COPY lesc_core ./lesc_core
COPY services ./services
RUN pip install . \
    && python -c "import torch, zenoh, mujoco, lesc_core, services.cli; print('torch', torch.__version__)"

# Run configs and the Zenoh config files (documentation of the session settings; see docs/deployment.md).
COPY deploy ./deploy
COPY configs ./configs

# An unprivileged user. /runs is created here owned by it, so a fresh named volume mounted on
# /runs inherits that ownership and every role can write its run directory.
RUN useradd --create-home --uid 1000 lesc \
    && mkdir -p /runs \
    && chown lesc:lesc /runs
USER lesc
VOLUME ["/runs"]

# The router listens here (clients connect out to it; they need no open port).
EXPOSE 7447

ENTRYPOINT ["lesc"]
CMD ["--help"]
