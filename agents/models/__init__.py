"""What is identified, structured by physics: mechanisms and tank cascades."""
