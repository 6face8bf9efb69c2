# colcon reads this file from the directory it runs in (the repo root). Each verb gets the four
# colcon packages as its base paths, so colcon never crawls the repo root, where pyproject.toml
# (the ROS-free core) and .venv would be taken for packages.
build:
  base-paths: [padai_msgs, padai_sim, padai_planner, padai_bringup]
  symlink-install: true
test:
  base-paths: [padai_msgs, padai_sim, padai_planner, padai_bringup]
list:
  base-paths: [padai_msgs, padai_sim, padai_planner, padai_bringup]
graph:
  base-paths: [padai_msgs, padai_sim, padai_planner, padai_bringup]
info:
  base-paths: [padai_msgs, padai_sim, padai_planner, padai_bringup]
