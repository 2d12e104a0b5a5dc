recorder:
  ros__parameters:
    use_sim_time: true
    output: ""           # bag directory ("" = rosbag2_<date>)
    compression: zstd    # zstd, lz4, none
    chunk_interval: 10.0 # sim s per chunk at most
    max_open_fraction: 0.005 # a SIGKILL loses at most this fraction of the messages written
    sample_time: 0.1
    stamp: publication   # log time = sim time of publication (exact under lag)
