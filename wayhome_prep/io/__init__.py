"""Reading and writing WOMD TFRecords (``tfrecord``) and encoding scenarios (``encode``)."""
