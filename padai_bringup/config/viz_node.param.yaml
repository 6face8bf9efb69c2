# Parameters of the Rerun visualisation node (padai_bringup viz_node); the fields of
# padai.tools.rerun_log.RerunSink, which holds their defaults and descriptions.
/**:
  ros__parameters:
    mode: save  # spawn (a viewer on 127.0.0.1), save (an .rrd file) or connect
    path: padai.rrd  # the .rrd file written in save mode
    connect_url: rerun+http://127.0.0.1:9876/proxy  # connect mode; spawn listens on its port
