"""Long-lived objects behind the API routes: the robot service and its camera stream."""
