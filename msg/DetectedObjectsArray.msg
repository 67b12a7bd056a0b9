DetectedObject[] objects
