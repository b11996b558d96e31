# What a campaign was asked to do: everything a replay needs to re-run the tuner from the bag alone.
builtin_interfaces/Time stamp
string campaign_id
string mode                 # feedback | feedforward | ripple
string settings_yaml        # the complete tuner settings (ift_ros.core.records.campaign_to_dict)
string trajectory_yaml      # the commanded reference (ift_ros.core.records.trajectory_to_dict)
ControllerParams initial    # the controller in force when the campaign started
uint64 first_experiment_id
string bag_path
