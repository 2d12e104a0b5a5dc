reference:
  ros__parameters:
    use_sim_time: true
    profile_file: ""        # profile YAML (see config/profiles/); empty: the paper's Fig. 11 accelerations
    sample_time: 0.1
    speed_lead: 1           # publishes R_ref(k+1) at sample k (eq. (23))
    opacity_lead: 4         # publishes Op_ref(k+d) at sample k; d of the identified model
    repeat: false
