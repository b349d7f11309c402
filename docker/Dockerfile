# The GIST-ILC workspace on the stock ROS 2 Jazzy distribution (Ubuntu 24.04, Python 3.12).
#
#   docker build -f docker/Dockerfile -t gantry-ilc:jazzy .     (from the repository root)
#
# Then `ros2 run gantry_sim plant`, `ros2 launch gantry_experiments experiment.launch.py` and
# `ros2 bag info` work in the container; docker/compose.yaml runs one node per container.
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONUNBUFFERED=1

# MCAP storage for `ros2 bag info` and launch_ros for `ros2 launch` (both come with ros-base
# today; named here so that the image keeps them), and python3-venv for the venv below.
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        ros-jazzy-rosbag2-storage-mcap \
        ros-jazzy-launch-ros \
        python3-venv \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /ws
COPY ros2_ws/src /ws/src

# Every dependency that package.xml declares with a rosdep key (rclpy, the message packages,
# python3-numpy, python3-yaml, ...) comes from apt, through rosdep.
RUN apt-get update \
    && rosdep update --rosdistro "$ROS_DISTRO" \
    && rosdep install --from-paths src --ignore-src --rosdistro "$ROS_DISTRO" -y \
    && rm -rf /var/lib/apt/lists/*

# What has no rosdep key (rosbags, matplotlib, numba, dask, optuna, foxglove-sdk,
# websockets) comes from PyPI, at the versions of
# requirements/lock-py312.txt; the lock also pins what they pull in (llvmlite for numba).
# numba 0.68.1 accepts apt's numpy 1.26 (it requires numpy >= 1.22, < 2.6), so the numpy
# constraint below holds.
#
# Why a venv with --system-site-packages and not `pip install --break-system-packages`:
# the venv sees apt's Python packages (numpy, yaml; ROS's own come through PYTHONPATH), and
# pip writes only into /opt/venv. Some pins of the lock are newer than copies that apt has
# already installed for ROS's tools (pyparsing, python-dateutil, packaging). System-wide,
# pip cannot upgrade a Debian-installed package (no RECORD file: uninstall-no-record-file),
# and shadowing it in /usr/local would change it under the ROS tools too; in the venv the
# newer copy is seen by our nodes only. numpy stays apt's (1.x on Ubuntu 24.04): the ROS
# message extensions are compiled against it and would break with a pip numpy 2, so the
# second constraint makes pip fail rather than replace it. colcon runs with the venv's
# interpreter, so the installed executables start with #!/opt/venv/bin/python3 and
# `ros2 run` needs no activation.
COPY requirements/lock-py312.txt /tmp/lock-py312.txt
RUN python3 -c 'import sys; assert sys.version_info[:2] == (3, 12), sys.version' \
    && python3 -m venv --system-site-packages /opt/venv \
    && grep -v '^numpy==' /tmp/lock-py312.txt > /tmp/constraints.txt \
    && python3 -c 'import numpy; print("numpy==" + numpy.__version__)' > /tmp/numpy-apt.txt \
    && /opt/venv/bin/python3 -m pip install --no-cache-dir \
        -c /tmp/constraints.txt -c /tmp/numpy-apt.txt \
        rosbags==0.11.9 matplotlib==3.11.2 numba==0.68.1 dask==2026.11.0 distributed==2026.11.0 \
        optuna==5.0.0 cmaes==0.13.1 foxglove-sdk==0.30.3 websockets==17.4 \
    && rm /tmp/lock-py312.txt /tmp/constraints.txt /tmp/numpy-apt.txt

RUN source "/opt/ros/$ROS_DISTRO/setup.bash" \
    && /opt/venv/bin/python3 -m colcon build \
        --build-base build --install-base install \
        --event-handlers console_cohesion+ \
    && rm -rf build log \
    && [ "$(head -n 1 install/gantry_sim/lib/gantry_sim/plant)" = '#!/opt/venv/bin/python3' ] \
    && source install/setup.bash \
    && ros2 pkg executables ilc_manager | grep -x 'ilc_manager manager' \
    && ros2 interface show gantry_interfaces/msg/TrialStatus | grep -q '^uint8 RUNNING' \
    && ros2 interface show gantry_interfaces/srv/Reset | grep -q '^uint32 attempt' \
    && /opt/venv/bin/python3 -c 'import rosbags, matplotlib, numba, numpy, yaml, rclpy'

# The venv first on PATH, so `python3` in the container is the nodes' interpreter; the ros2
# CLI keeps its own #!/usr/bin/python3.
ENV PATH=/opt/venv/bin:$PATH
COPY docker/entrypoint.sh /entrypoint.sh
RUN chmod 0755 /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
