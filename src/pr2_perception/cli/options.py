"""Command-line pieces shared by the scripts: feature options, the seed's ROS argument filtering."""
import dataclasses

from ..perception.features import FeatureConfig


def without_ros_arguments(argv):
    """argv without ROS remappings (name:=value), as rospy.myargv gives, so a script started by rosrun/roslaunch
    parses only its own options (and the CLI needs no rospy)."""
    return [a for a in argv if ":=" not in a]


def add_feature_options(parser, default_config_help):
    group = parser.add_argument_group("features (default: %s)" % default_config_help)
    group.add_argument("--feature-config", metavar="YAML",
                       help="FeatureConfig fields (top level or under features:), e.g. {color_bins: 64}")
    group.add_argument("--color-bins", type=int, help="colour histogram bins per channel")
    group.add_argument("--normal-bins", type=int, help="normal histogram bins per component")
    group.add_argument("--normal-radius", type=float, metavar="M", help="normal estimation radius (m)")
    group.add_argument("--rgb", dest="using_hsv", action="store_false", default=None,
                       help="RGB colour histograms instead of HSV")
    group.add_argument("--shape", dest="include_shape", action="store_true", default=None,
                       help="append the PCA shape descriptor")
    group.add_argument("--no-shape", dest="include_shape", action="store_false", help="leave it out")


def feature_config_from_args(args, base: FeatureConfig) -> FeatureConfig:
    """base, then --feature-config's fields, then the single options; raises ConfigError naming the bad value."""
    config = FeatureConfig.from_yaml(args.feature_config, base) if args.feature_config else base
    changes = {k: v for k, v in (("color_bins", args.color_bins), ("normal_bins", args.normal_bins),
                                 ("normal_radius_m", args.normal_radius), ("using_hsv", args.using_hsv),
                                 ("include_shape", args.include_shape)) if v is not None}
    return dataclasses.replace(config, **changes) if changes else config
