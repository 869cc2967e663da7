"""The Textual app: screens read services and core state; they never touch a device or a file directly."""
