# One image for every lesc role: router, learner, planner, actor and evaluator (docs/algorithm.md §5.16).
#
# Build it with deploy/build-image.sh (docs/deployment.md), which prepares the build context:
#   requirements.txt   the dependencies of pyproject.toml, without the project itself
#   constraints.txt    the versions they were tested with (`pip freeze` of the builder's venv; may be empty)
#   build-ca.crt       the CA bundle pip trusts on the build host (for TLS-inspecting proxies); deps stage only
#   wheels/            local wheels, at least the torch CPU wheel (may be empty: then the CPU index)
#   project/           pyproject.toml, README.md, lesc_core/, services/, deploy/, configs/
# and, with no --base, a Debian base image made by debootstrap (no Docker Hub needed).
#
# Layer order: base → venv with torch → dependencies → project. A change of code rebuilds only the
# last stage's two project layers; the dependency stage stays cached. The wheels and pip's build
# files stay in the `deps` stage: the final image only copies the finished virtual environment.
#
# CPU only: the actors step MuJoCo on CPU and the default learner device is "cpu". No OpenGL
# libraries are needed (the Images view is rendered in numpy; only render_mode="rgb_array" needs GL).
ARG BASE=lesc-base:bookworm

FROM ${BASE} AS deps
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONDONTWRITEBYTECODE=1 PIP_CERT=/tmp/build-ca.crt
COPY build-ca.crt /tmp/build-ca.crt
RUN { [ -s /tmp/build-ca.crt ] || cp /etc/ssl/certs/ca-certificates.crt /tmp/build-ca.crt; } \
    && python3 -m venv /opt/lesc
# torch first, so that the dependencies find torch==2.13.0 satisfied and never pull a CUDA build from
# PyPI: from the given wheels only (--no-index; its own dependencies come with the next layer), else
# from the official CPU index.
COPY wheels/ /wheels/
RUN /opt/lesc/bin/pip install --no-index --no-deps --find-links /wheels torch==2.13.0 \
    || /opt/lesc/bin/pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
COPY requirements.txt constraints.txt /tmp/
# then the pinned dependencies; last, the parts of torch no role imports are dropped: C++ headers, its
# own test suite and test binaries, CMake files (≈ 200 MB)
RUN /opt/lesc/bin/pip install --find-links /wheels -r /tmp/requirements.txt -c /tmp/constraints.txt setuptools \
    && /opt/lesc/bin/python -c "import torch; assert torch.__version__.endswith('+cpu'), torch.__version__" \
    && cd /opt/lesc/lib/python3.11/site-packages/torch \
    && rm -rf include test share/cmake bin/*Test bin/test_* bin/protoc* lib/*_test.so

FROM ${BASE}
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PATH=/opt/lesc/bin:$PATH
# An unprivileged user. /runs is created here owned by it, so a fresh named volume mounted on
# /runs inherits that ownership and every role can write its run directory.
RUN useradd --create-home --uid 1000 lesc \
    && mkdir -p /runs \
    && chown lesc:lesc /runs
COPY --from=deps /opt/lesc /opt/lesc

WORKDIR /app
# The package itself (non-editable; setuptools is already in the venv, so no build isolation and no
# network). README.md is the project's readme in pyproject.toml. Run configs and the Zenoh config files
# (see docs/deployment.md) come along in /app/deploy and /app/configs.
COPY project/ /app/
RUN pip install --no-deps --no-build-isolation --no-compile . \
    && rm -rf build *.egg-info \
    && python -c "import torch, zenoh, mujoco, lesc_core, services.cli; print('torch', torch.__version__)" \
    && python -c "from services.recording.foxglove_scene import topic_schemas; topic_schemas()"

USER lesc
# /runs (owned by lesc) is where a volume goes: compose mounts the named volume `runs` there, `docker run` takes
# `-v NAME:/runs`. No VOLUME line: it gave every container without that mount (the router) an anonymous volume
# that `docker-compose down -v` left behind.

# The router listens here (clients connect out to it; they need no open port).
EXPOSE 7447

ENTRYPOINT ["lesc"]
CMD ["--help"]
