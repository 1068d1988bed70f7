"""Series of runs and what they answer: the article's studies (article.py), the traction
demand of a whole-vehicle wet ride, the maximum torque of a test-ride programme (programme.py,
maxtorque.py, extremes.py) and its report."""
