"""The study's questions: the post-game survey (agree/disagree statements about the agent) and the rules quiz
a participant passes before playing, with its answers.  The page and the server both read them."""

SURVEY = (("aggressively", "The agent played aggressively."),
          ("generously", "The agent played generously."),
          ("wisely", "The agent played wisely."),
          ("predictable", "The agent was predictable."),
          ("computer", "I felt the agent was a computer."))
QUIZ = (
    ("collide", "What happens when both cars end up in the same cell (or drive through each other)?",
     (("crash", "Both lose 100 points and the game ends"), ("nothing", "Nothing, the cars pass"),
      ("agent", "Only the other car loses points"))),
    ("arrive", "How many points do you get for reaching the right end of the road?",
     (("30", "30 points"), ("100", "100 points"), ("0", "No points"))),
    ("step", "What does every move cost you until you arrive?",
     (("1", "1 point"), ("0", "Nothing"), ("10", "10 points"))),
)
QUIZ_ANSWERS = {"collide": "crash", "arrive": "30", "step": "1"}
