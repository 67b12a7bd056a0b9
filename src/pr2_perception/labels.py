"""Label constants shared by the classifier, the pick-list planner and the evaluation (a light module: no sklearn)."""

# the label of a cluster the classifier is not confident about (or finds unlike every trained object); never a
# class name, never matched to a pick-list item
UNKNOWN_LABEL = "unknown"
